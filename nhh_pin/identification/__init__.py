"""Identification of the nHH's parameters from experiments on the device (or its twin).

* :class:`ClosedChainRegressor`: the closed chain's actuated efforts as a linear function of the bodies'
  standard parameters, the motors' armature and the joints' friction;
* :func:`base_parameters` -> :class:`BaseParameters`: the identifiable combinations (QR with column pivoting);
* :func:`consistent_fit`: least squares with every body physically consistent (log-Cholesky parameters);
* :func:`static_plan`, :func:`run_static_experiment` -> :class:`StaticLog`: the static-pose experiment, each pose
  crossed slowly from both sides (:mod:`~nhh_pin.identification.static`);
* :func:`fit_gravity` -> :class:`GravityFit`: gravity base parameters with 95 % intervals; :func:`complete_consistent`,
  :func:`identified_model`: consistent bodies and the :class:`~nhh_pin.model.IdentifiedModel`
  (:mod:`~nhh_pin.identification.gravity`);
* :func:`fit_with_payload`: torque-constant factors and base parameters from a known payload
  (:mod:`~nhh_pin.identification.payload`);
* :func:`calibrate` -> :class:`CalibrationResult`: the encoder offsets, the IMU's bias and alignment and the
  3-RRR's identifiable geometry from encoder and IMU readings at static poses (:func:`pose_plan`,
  :func:`collect_readings`, :func:`with_encoder_offsets`);
* :func:`optimise_excitation` -> :class:`FourierExcitation`: excitation trajectories for the dynamic base parameters;
* :func:`run_excitation`, :func:`identification_data`, :func:`weighted_least_squares`, :func:`identify`: the
  dynamic identification from a run on the device (or its twin); :func:`identification_run`: one measured seed;
* :class:`ParameterPrior`, :func:`parameter_prior`, :func:`gaussian_posterior`: what a lab knows before the
  experiment (the CAD's tolerances, the friction's order of magnitude), combined with the data
  (:mod:`~nhh_pin.identification.prior`).
"""

from .base import BASE_KINDS, BaseParameters, base_parameters, random_states
from .calibration import (
    CALIBRATION_PARAMETERS,
    GEOMETRY_PARAMETERS,
    CalibrationReadings,
    CalibrationResult,
    NotIdentifiable,
    calibrate,
    collect_readings,
    identifiability,
    pose_plan,
    with_encoder_offsets,
)
from .consistency import ConsistentFit, consistent_fit, log_cholesky, log_cholesky_to_parameters, parameter_scales
from .dynamic import (
    DynamicFit,
    ExcitationLog,
    FilterSettings,
    IdentificationData,
    identification_data,
    identify,
    prediction_rms,
    residual_inflation,
    run_excitation,
    true_parameters,
    weighted_least_squares,
)
from .excitation import FourierExcitation, base_condition_number, optimise_excitation
from .gravity import GravityFit, base_matrix, complete_consistent, fit_gravity, gravity_rows, identified_model
from .payload import fit_with_payload, payload_device, payload_torques
from .prior import ParameterPrior, gaussian_posterior, parameter_prior
from .regressor import INERTIAL_NAMES, ClosedChainRegressor, ModelParameters
from .static import (
    EXPERIMENT_SETTINGS,
    StaticLog,
    StaticPlan,
    crossing,
    frozen_friction_from,
    run_on_twin,
    run_static_experiment,
    static_plan,
)
from .study import RunResult, identification_run

__all__ = ["BASE_KINDS", "EXPERIMENT_SETTINGS", "INERTIAL_NAMES", "BaseParameters", "ClosedChainRegressor",
           "ConsistentFit", "GravityFit", "ModelParameters", "StaticLog", "StaticPlan", "base_matrix", "base_parameters",
           "complete_consistent", "consistent_fit", "crossing", "fit_gravity", "fit_with_payload", "frozen_friction_from",
           "gravity_rows", "identified_model", "log_cholesky", "parameter_scales", "payload_device", "payload_torques",
           "random_states",
           "run_on_twin", "run_static_experiment", "static_plan",
           "CALIBRATION_PARAMETERS", "GEOMETRY_PARAMETERS", "CalibrationReadings", "CalibrationResult", "NotIdentifiable",
           "calibrate", "collect_readings", "identifiability", "pose_plan", "with_encoder_offsets"]
__all__ += ["DynamicFit", "ExcitationLog", "FilterSettings", "FourierExcitation", "IdentificationData", "RunResult",
            "base_condition_number", "identification_data", "identification_run", "identify",
            "log_cholesky_to_parameters", "optimise_excitation", "prediction_rms", "run_excitation", "true_parameters",
            "weighted_least_squares"]
__all__ += ["ParameterPrior", "gaussian_posterior", "parameter_prior", "residual_inflation"]
