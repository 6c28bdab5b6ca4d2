"""Write the URDF tree of a design (default: the paper's optimum into robots/nhh.urdf)."""

import argparse
from pathlib import Path

from nhh_pin import Design
from nhh_pin.urdf import default_urdf_path, write_urdf


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=None, help="output URDF path (default: robots/nhh.urdf)")
    args = parser.parse_args()
    design = Design.load(args.design) if args.design else Design.paper()
    path = write_urdf(args.out or default_urdf_path(), design)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
