"""NSGA-II synthesis: Dask and serial paths agree; problem definition; knee; bad input."""

import math
from dataclasses import replace

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.candidate import Candidate
from nhh_pin.analysis.multiobjective import DaskCluster, SynthesisSpec, knee_index, run_nsga2
from nhh_pin.analysis.performance import WorkspaceGrid, evaluate


@pytest.fixture(scope="module")
def spec():
    base = replace(nhh_pin.Design(), self_rotation_max=math.radians(20))
    return SynthesisSpec(grid=WorkspaceGrid(6, 2, 3, 2), mu_grid=WorkspaceGrid(8, 3, 5, 2), base=base)


@pytest.fixture(scope="module")
def narrow_spec(spec):
    """Bounds around a design known to be feasible, so that a tiny run has a non-empty Pareto set."""
    x0 = np.array([99.0, 91.5, 45.0, 210.0, 102.0])
    return replace(spec, lower_mm=tuple(x0 - [4, 4, 4, 10, 2]), upper_mm=tuple(x0 + [1, 4, 4, 10, 4]))


def test_dask_path_gives_the_serial_pareto_set(narrow_spec):
    spec = narrow_spec
    serial = run_nsga2(spec, population=8, max_generations=3, seed=4)
    cluster = DaskCluster(2, processes=False)
    with cluster as client:
        runs = [run_nsga2(spec, population=8, max_generations=3, seed=4, client=client, batches=b) for b in (0, 3)]
    assert cluster.client is None and cluster.cluster is None  # closed on exit
    for dask in runs:  # one task per design, and 3 tasks per population
        assert serial.n_eval == dask.n_eval == 24 and serial.n_gen == dask.n_gen == 3
        np.testing.assert_array_equal(serial.X, dask.X)
        np.testing.assert_array_equal(serial.F, dask.F)
        for a, b in zip(serial.least_infeasible, dask.least_infeasible):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_equal(serial.history, dask.history)
    assert len(serial.X) >= 1  # a non-empty Pareto set was compared


def test_objectives_and_constraints_are_the_worst_cases(spec):
    x = np.array([99.9, 91.5, 40.1, 199.8, 100.1]) / 1000
    F, G = spec.objectives_and_constraints(x)
    p = evaluate(Candidate.from_vector(x, spec.base), grid=spec.grid, mu_grid=spec.mu_grid)
    assert F.tolist() == [-p.force, p.apparent_mass, p.footprint]
    assert G[0] == pytest.approx(spec.mu_p_min - p.mu_p) and G[1] == pytest.approx(p.gravity_load - 0.5)
    assert G[2] == 0.0 and p.footprint == pytest.approx(x[3] / math.sqrt(3))
    # the dexterity GA's optimum has a parallel singularity inside |phi| <= 50 deg: infeasible
    F50, G50 = SynthesisSpec().objectives_and_constraints(np.array([100.0, 100.0, 40.0, 259.2, 100.0]) / 1000)  # L3 40
    assert G50[0] > 0


def test_min_platform_radius_is_a_bound():
    s = SynthesisSpec(min_platform_radius=0.045)
    assert s.lower[2] == pytest.approx(0.045) and s.lower[0] == pytest.approx(0.010)
    assert SynthesisSpec(min_platform_radius=0.010).lower[2] == pytest.approx(0.020)


def test_knee_is_the_compromise():
    F = np.array([[0.0, 10.0], [1.0, 1.0], [10.0, 0.0], [6.0, 5.0]])
    assert knee_index(F) == 1
    with pytest.raises(nhh_pin.InputError):
        knee_index(np.zeros((0, 3)))


def test_bad_spec_raises():
    with pytest.raises(nhh_pin.InputError, match="min_platform_radius"):
        SynthesisSpec(min_platform_radius=0.08)
    with pytest.raises(nhh_pin.InputError, match="mu_p_min"):
        SynthesisSpec(mu_p_min=1.5)
    with pytest.raises(nhh_pin.InputError, match="population"):
        run_nsga2(SynthesisSpec(), population=2)
    with pytest.raises(nhh_pin.InputError, match="batches"):
        run_nsga2(SynthesisSpec(), batches=-1)
    with pytest.raises(nhh_pin.InputError, match="workers"):
        DaskCluster(-1)
    with pytest.raises(nhh_pin.InputError, match="bounds"):
        SynthesisSpec(lower_mm=(10.0, 10.0, 20.0, 100.0), upper_mm=(100.0, 100.0, 70.0, 300.0, 250.0))
