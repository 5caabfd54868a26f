"""Simulation result record: time series with units, metrics and the inputs that made it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SimResult"]

UNITS = {
    "t": "s", "q": "m, rad, rad", "qd": "m/s, rad/s, rad/s", "lengths": "m", "ldot": "m/s", "pose": "m, rad",
    "ref": "m, m/s, m/s^2", "F_cmd": "N", "F_act": "N", "mass_hat": "kg", "flags": "bitmask",
}


@dataclass
class SimResult:
    """Closed-loop run. Arrays are (N, ...) over the samples ``t``.

    ``q`` is ``(z, alpha, beta)`` (reduced, rigid) or the leg lengths (decoupled);
    ``pose`` is the exact platform pose ``[x, y, z, alpha, beta, gamma]`` for all plants.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    lengths: np.ndarray
    ldot: np.ndarray
    pose: np.ndarray
    ref: np.ndarray  # (N, 3, 3) [pos, vel, acc] x leg
    F_cmd: np.ndarray
    F_act: np.ndarray
    mass_hat: np.ndarray
    flags: np.ndarray
    inputs: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    completed: bool = True
    extra: dict[str, Any] = field(default_factory=dict)  # plant-specific series, e.g. tyre loads [N]

    units = UNITS

    def tracking_error(self) -> np.ndarray:
        return self.lengths - self.ref[:, 0, :]

    def to_dict(self) -> dict[str, Any]:
        return {"inputs": self.inputs, "metrics": self.metrics, "units": UNITS, "completed": self.completed}

    def to_netcdf(self, path: str | Path) -> Path:
        """Write NetCDF-3 (``scipy.io.netcdf_file``) with a units attribute on every variable.

        scipy's writer is used instead of xarray/netCDF4 to avoid a heavy dependency for flat series.
        """
        import json

        from scipy.io import netcdf_file


        p = Path(path)
        tmp = p.with_name(f".{p.name}.part")
        with netcdf_file(tmp, "w", version=2) as f:
            f.createDimension("time", self.t.size)
            f.createDimension("leg", 3)
            f.createDimension("six", 6)
            f.createDimension("deriv", 3)

            def var(name, data, dims):
                v = f.createVariable(name, "d" if data.dtype.kind == "f" else "i", dims)
                v[:] = data
                v.units = UNITS.get(name, "")

            var("t", self.t, ("time",))
            var("q", self.q, ("time", "leg"))
            var("qd", self.qd, ("time", "leg"))
            var("lengths", self.lengths, ("time", "leg"))
            var("ldot", self.ldot, ("time", "leg"))
            var("pose", self.pose, ("time", "six"))
            var("ref", self.ref, ("time", "deriv", "leg"))
            var("F_cmd", self.F_cmd, ("time", "leg"))
            var("F_act", self.F_act, ("time", "leg"))
            var("mass_hat", self.mass_hat, ("time", "leg"))
            var("flags", self.flags.astype(np.int32), ("time",))
            f.inputs = json.dumps(self.inputs, default=str)
            f.metrics = json.dumps(self.metrics, default=_json_default)
        tmp.replace(p)
        return p

    def plot(self, ax=None, *, title: str | None = None):
        """Leg tracking, forces, attitude and (if any) identified masses. Returns the figure."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        has_m = bool(np.any(self.mass_hat != 0))
        n = 4 if has_m else 3
        fig, axs = plt.subplots(n, 1, figsize=(9, 2.4 * n), sharex=True, constrained_layout=True)
        for i in range(3):
            axs[0].plot(self.t, self.lengths[:, i], label=f"l{i + 1}")
            axs[0].plot(self.t, self.ref[:, 0, i], "k--", lw=0.8)
        axs[0].set_ylabel("leg length [m]")
        axs[0].legend(fontsize=7, ncol=3)
        for i in range(3):
            axs[1].plot(self.t, self.F_act[:, i], label=f"F{i + 1}")
        axs[1].set_ylabel("actuator force [N]")
        axs[1].legend(fontsize=7, ncol=3)
        axs[2].plot(self.t, np.degrees(self.pose[:, 3]), label="roll alpha")
        axs[2].plot(self.t, np.degrees(self.pose[:, 4]), label="pitch beta")
        axs[2].set_ylabel("attitude [deg]")
        axs[2].legend(fontsize=7)
        if has_m:
            for i in range(3):
                axs[3].plot(self.t, self.mass_hat[:, i], label=f"m{i + 1} identified")
            true = self.inputs.get("true_mass_kg")
            if true:
                for v in true:
                    axs[3].axhline(v, color="k", lw=0.6, ls=":")
            axs[3].set_ylabel("mass [kg]")
            axs[3].legend(fontsize=7, ncol=3)
        axs[-1].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
        return fig


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating,)):
        return None if not math.isfinite(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    return str(o)
