"""`gateway fit plane|circle|sphere|cylinder --points FILE.csv`: least-squares fits as JSON (mm)."""

from __future__ import annotations

import argparse

from gateway.cli.common import CliFailure, print_json
from gateway.metrology.circles import fit_circle_3d
from gateway.metrology.csvio import read_points_csv
from gateway.metrology.cylinders import fit_cylinder
from gateway.metrology.planes import fit_plane
from gateway.metrology.probe import compensate_probe
from gateway.metrology.results import CircleFit, CylinderFit, PlaneFit, SphereFit, fit_json
from gateway.metrology.spheres import fit_sphere

FEATURES = ("plane", "circle", "sphere", "cylinder")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `fit` subcommand."""
    fit = subparsers.add_parser("fit", help="least-squares fit of a plane, circle, sphere or cylinder to CSV points")
    fit.add_argument("feature", choices=FEATURES, help="feature to fit")
    fit.add_argument("--points", required=True, help="CSV with header x,y,z (mm) and optional integer ring")
    fit.add_argument("--tip-radius", type=float, default=0.0, help="probe tip radius in mm to compensate (default 0)")
    fit.add_argument(
        "--side",
        choices=("inside", "outside"),
        default="outside",
        help="probe side: inside a hole/bore, outside a boss/ball; for a plane, outside = on the normal side",
    )
    fit.add_argument("--plane", help="circle only: CSV of plane points; the circle is fitted in that plane")
    fit.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    table = read_points_csv(args.points)
    if args.plane and args.feature != "circle":
        raise CliFailure("--plane applies to circles only")
    if args.tip_radius < 0:
        raise CliFailure("--tip-radius must be a non-negative length in mm")
    fit: PlaneFit | CircleFit | SphereFit | CylinderFit
    if args.feature == "plane":
        fit = fit_plane(table.points)
    elif args.feature == "circle":
        plane = fit_plane(read_points_csv(args.plane).points) if args.plane else None
        fit = fit_circle_3d(table.points, plane=plane)
    elif args.feature == "sphere":
        fit = fit_sphere(table.points)
    else:
        fit = fit_cylinder(table.points, rings=table.rings)
    if args.tip_radius:
        fit = compensate_probe(fit, args.tip_radius, args.side)
    out = fit_json(fit)
    out["feature"] = args.feature
    out["tip_radius"] = args.tip_radius
    if args.tip_radius:
        out["side"] = args.side
    print_json(out)
    return 0
