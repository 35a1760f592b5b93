"""One stride of the R-SLIP template: touchdown -> stance -> lift-off -> flight -> next touchdown.

python examples/rslip_stride.py --speed 1.5 --alpha-deg 30 --beta-deg 60 --plot stride.png
"""

from __future__ import annotations

import argparse
import math


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.5, help="touchdown speed V_amp [m/s]")
    parser.add_argument("--alpha-deg", type=float, default=30.0, help="touchdown velocity angle below horizontal")
    parser.add_argument("--beta-deg", type=float, default=60.0, help="landing angle")
    parser.add_argument("--plot", default=None, help="write the mass path (stance + flight) to this PNG")
    parser.add_argument("--duration", type=float, default=None, help="accepted for uniformity; unused")
    args = parser.parse_args()

    from kangaroo_pin.rslip.stride import stride

    res = stride(args.speed, math.radians(args.alpha_deg), math.radians(args.beta_deg))
    for k, v in res.figures().items():
        print(f"{k:>28}: {v}")
    if args.plot and res.com_x_m is not None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 3))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.plot(res.com_x_m, res.com_z_m, color="tab:orange", lw=2, label="stance")
        if res.flight_com_x_m is not None:
            ax.plot(res.flight_com_x_m, res.flight_com_z_m, color="0.4", label="flight")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
