"""``lubmon ehl``: solve one line contact with the isothermal (mixed) EHL model and print the result."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

# Defaults are the paper's Table 1 (Xu et al. 2025) with alpha = 2.1e-8 1/Pa (REFERENCE.md section 1).
_DEFAULTS = {
    "load": 500.0,
    "length": 10e-3,
    "radius": 5.4e-3,
    "e_prime": 219.78e9,
    "eta0": 0.096,
    "alpha": 2.1e-8,
    "rho0": 880.0,
}


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``ehl`` command."""
    parser = subparsers.add_parser(
        "ehl",
        help="solve a lubricated line contact (film thickness, contact ratios, friction)",
        description=(
            "Solve the isothermal steady line-contact EHL problem (Reynolds with cavitation, elastic "
            "deformation, load balance; Patir-Cheng flow factors and Greenwood-Tripp asperity contact "
            "when --sq is given) and print central, minimum and Hertz-zone mean film, contact area and "
            "load ratios, friction coefficient and pressures. Defaults are the paper's Table 1 contact "
            "(R = 5.4 mm, L = 10 mm, E' = 219.78 GPa, eta0 = 0.096 Pa s, alpha = 2.1e-8 1/Pa, 500 N). "
            "SI units throughout."
        ),
    )
    parser.add_argument("--load", type=float, default=_DEFAULTS["load"], help="normal load [N] (500)")
    parser.add_argument("--length", type=float, default=_DEFAULTS["length"], help="contact length [m] (0.01)")
    parser.add_argument(
        "--radius", type=float, default=_DEFAULTS["radius"], help="equivalent radius [m] (0.0054)"
    )
    parser.add_argument(
        "--speed", type=float, required=True, help="mean entrainment velocity (u1 + u2) / 2 [m/s]"
    )
    parser.add_argument(
        "--e-prime", type=float, default=_DEFAULTS["e_prime"], help="reduced modulus E' [Pa] (219.78e9)"
    )
    parser.add_argument(
        "--eta0", type=float, default=_DEFAULTS["eta0"], help="ambient viscosity [Pa s] (0.096)"
    )
    parser.add_argument(
        "--alpha",
        type=float,
        default=_DEFAULTS["alpha"],
        help="pressure-viscosity coefficient [1/Pa] (2.1e-8)",
    )
    parser.add_argument(
        "--rho0", type=float, default=_DEFAULTS["rho0"], help="ambient density [kg/m^3] (880)"
    )
    parser.add_argument(
        "--viscosity", choices=("barus", "roelands"), default="barus", help="viscosity law (default barus)"
    )
    parser.add_argument(
        "--density",
        choices=("dowson-higginson", "incompressible"),
        default="dowson-higginson",
        help="density law (default dowson-higginson)",
    )
    parser.add_argument(
        "--sq", type=float, default=None, help="composite RMS roughness [m]; smooth if omitted"
    )
    parser.add_argument(
        "--correlation-length",
        type=float,
        default=None,
        help="roughness correlation length [m]; default from the model's RMS slope",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated rough profile (0)")
    parser.add_argument("--slide-roll-ratio", type=float, default=0.0, help="(u1 - u2) / u_m [-] (0)")
    parser.add_argument(
        "--boundary-friction", type=float, default=0.15, help="asperity friction f_b [-] (0.15)"
    )
    parser.add_argument(
        "--nodes", type=int, default=None, help="grid nodes, at most 40000 (solver default if omitted)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def run(args: argparse.Namespace) -> int:
    """Solve and print; exit code 0 on success, 2 on bad input, 1 if the solver did not converge."""
    from models.exceptions import ConvergenceError, ModelInputError
    from models.lubrication import (
        LineContact,
        RoughnessModel,
        dowson_higginson_min_film,
        hamrock_groups,
        moes_central_film_m,
        pan_hamrock_films,
        solve_line_contact,
    )
    from models.lubrication.solver import MAX_NODES

    try:
        if args.nodes is not None and args.nodes > MAX_NODES:
            # The solver takes any explicit grid (for convergence studies in code), but a grid of 10^8
            # nodes ran for minutes with memory growing by about 7 kB per node before anyone stopped it.
            raise ModelInputError(
                f"--nodes {args.nodes} is more than {MAX_NODES}, the largest grid the solver chooses itself "
                "(which resolves every contact in its range)"
            )
        contact = LineContact(
            load_n=args.load,
            length_m=args.length,
            radius_m=args.radius,
            e_prime_pa=args.e_prime,
            eta0_pa_s=args.eta0,
            alpha_pa_inv=args.alpha,
            rho0_kg_m3=args.rho0,
            boundary_friction=args.boundary_friction,
        )
        roughness = (
            None if args.sq is None else RoughnessModel.from_seed(args.sq, args.correlation_length, args.seed)
        )
        solution = solve_line_contact(
            contact,
            args.speed,
            roughness=roughness,
            slide_roll_ratio=args.slide_roll_ratio,
            viscosity=args.viscosity,
            density=args.density,
            nodes=args.nodes,  # None: the solver's automatic grid
        )
        groups = hamrock_groups(
            args.load, args.length, args.radius, args.e_prime, args.eta0, args.alpha, args.speed
        )
    except ModelInputError as err:
        print(f"lubmon ehl: invalid input: {err}", file=sys.stderr)
        return 2
    except ConvergenceError as err:
        print(f"lubmon ehl: the solver did not converge: {err}", file=sys.stderr)
        return 1
    ph_min, ph_c = pan_hamrock_films(groups, args.radius)
    out: dict[str, Any] = {
        "h_central_m": solution.h_central_m,
        "h_min_m": solution.h_min_m,
        "h_mean_hertz_m": solution.h_mean_hertz_m,
        "contact_area_ratio": solution.contact_area_ratio,
        "hertz_zone_contact_fraction": solution.hertz_zone_contact_fraction,
        "real_contact_area_ratio": solution.real_contact_area_ratio,
        "contact_load_ratio": solution.contact_load_ratio,
        "friction_coefficient": solution.friction_coefficient,
        "fluid_friction_coefficient": solution.friction.fluid_coefficient,
        "boundary_friction_coefficient": solution.friction.boundary_coefficient,
        "max_pressure_pa": solution.max_pressure_pa,
        "hertz_half_width_m": solution.hertz_half_width_m,
        "hertz_pressure_pa": solution.hertz_pressure_pa,
        "min_film_ratio": _finite_or_none(solution.min_film_ratio),
        "speed_m_s": solution.speed_m_s,
        "slide_roll_ratio": solution.slide_roll_ratio,
        "viscosity": args.viscosity,
        "density": args.density,
        "sq_m": args.sq,
        "nodes": solution.nodes,
        "iterations": solution.iterations,
        "linear_iterations": solution.linear_iterations,
        "residual": solution.residual,
        "load_residual": solution.load_residual,
        "converged": solution.converged,
        "formulas": {
            "dowson_higginson_h_min_m": dowson_higginson_min_film(groups, args.radius),
            "pan_hamrock_h_min_m": ph_min,
            "pan_hamrock_h_c_m": ph_c,
            "moes_h_c_m": moes_central_film_m(groups, args.radius),
        },
    }
    if args.json:
        print(json.dumps(out))
        return 0
    width = max(len(k) for k in out)
    # JSON keeps null; the text says why a value is missing (only smooth surfaces have none so far).
    missing = "n/a (smooth surfaces: no --sq given)" if args.sq is None else "n/a"
    for key, value in out.items():
        if isinstance(value, dict):
            for sub, sub_value in value.items():
                print(f"{sub:<{width}}  {sub_value:.6g}")
        elif isinstance(value, float):
            print(f"{key:<{width}}  {value:.6g}")
        elif value is None:
            print(f"{key:<{width}}  {missing}")
        else:
            print(f"{key:<{width}}  {value}")
    return 0
