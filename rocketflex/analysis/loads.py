"""Loads envelope over a flight: the largest internal loads along the body and q alpha against time (docs/loads.md).

From a :class:`rocketflex.analysis.simulate.SimulationResult` whose outputs hold the force-summation loads
``load_fs.<Mx|My|Mz|Vy|Vz|N>.<k>`` (and the mode-displacement ``load.<My|Mz>.<k>``) at the model's output
stations: per station the maximum over time of the resultant bending moment |M| = hypot(M_y, M_z), the
resultant shear |V| = hypot(V_y, V_z), the largest compression and tension N, and the time of each maximum;
and q alpha (total angle of attack) against time, NaN below the airspeed gate of the angle of attack
(``rocketflex.analysis.simulate.ALPHA_GATE_AIRSPEED``), as in ``SimulationResult.summary``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rocketflex.eom.layout import load_fs_name, load_name


@dataclass(frozen=True)
class LoadsEnvelope:
    """The loads envelope of one flight (module docstring). Build it with :func:`loads_envelope`.

    Attributes
    ----------
    stations : (ns,) ndarray
        Output stations [m] from the nose.
    max_moment : (ns,) ndarray
        Largest resultant bending moment hypot(M_y, M_z) by force summation [N m].
    time_max_moment : (ns,) ndarray
        Time of each [s].
    max_moment_modal : (ns,) ndarray
        The same from the mode-displacement loads ``load.My``, ``load.Mz`` [N m] (NaN where absent).
    max_shear : (ns,) ndarray
        Largest resultant shear hypot(V_y, V_z) [N].
    time_max_shear : (ns,) ndarray
        Time of each [s].
    max_compression : (ns,) ndarray
        Largest axial compression, -min N (tension-positive N) [N].
    time_max_compression : (ns,) ndarray
        Time of each [s].
    max_tension : (ns,) ndarray
        Largest axial tension max N (0 where the station is never in tension) [N].
    times : (n,) ndarray
        Flight times [s].
    q_alpha : (n,) ndarray
        Dynamic pressure times total angle of attack [Pa rad].
    variant : str
        The model's variant.
    """

    stations: np.ndarray
    max_moment: np.ndarray
    time_max_moment: np.ndarray
    max_moment_modal: np.ndarray
    max_shear: np.ndarray
    time_max_shear: np.ndarray
    max_compression: np.ndarray
    time_max_compression: np.ndarray
    max_tension: np.ndarray
    times: np.ndarray = field(repr=False)
    q_alpha: np.ndarray = field(repr=False)
    variant: str = ""

    #: columns of :meth:`to_dataframe` and their units
    UNITS = {"station_m": "m", "max_moment_nm": "N m", "time_max_moment_s": "s", "max_moment_modal_nm": "N m",
             "max_shear_n": "N", "time_max_shear_s": "s", "max_compression_n": "N",
             "time_max_compression_s": "s", "max_tension_n": "N"}

    def __repr__(self) -> str:
        k = int(np.argmax(self.max_moment))
        finite = self.q_alpha[np.isfinite(self.q_alpha)]
        return (f"LoadsEnvelope({self.variant or 'flight'}, {len(self.stations)} stations, max |M| "
                f"{self.max_moment[k]:.3g} N m at {self.stations[k]:.1f} m, t = {self.time_max_moment[k]:.1f} s; "
                f"max q alpha {finite.max() if len(finite) else float('nan'):.3g} Pa rad)")

    def to_dict(self) -> dict:
        """Plain JSON-ready dict: the per-station columns (as :meth:`to_dataframe`), the peaks and their units.

        Returns
        -------
        dict
            ``stations`` (column name -> list), ``units`` (column name -> unit), ``max_moment_nm``,
            ``station_of_max_moment_m``, ``time_of_max_moment_s``, ``max_shear_n``, ``max_compression_n``,
            ``max_q_alpha_pa_rad``, ``time_of_max_q_alpha_s``.
        """
        df = self._columns()
        k = int(np.argmax(self.max_moment))
        finite = np.isfinite(self.q_alpha)
        kq = int(np.argmax(np.where(finite, self.q_alpha, -np.inf))) if finite.any() else None
        return {"variant": self.variant,
                "stations": {key: [float(v) if np.isfinite(v) else None for v in col] for key, col in df.items()},
                "units": dict(self.UNITS),
                "max_moment_nm": float(self.max_moment[k]), "station_of_max_moment_m": float(self.stations[k]),
                "time_of_max_moment_s": float(self.time_max_moment[k]),
                "max_shear_n": float(np.max(self.max_shear)),
                "max_compression_n": float(np.max(self.max_compression)),
                "max_q_alpha_pa_rad": None if kq is None else float(self.q_alpha[kq]),
                "time_of_max_q_alpha_s": None if kq is None else float(self.times[kq])}

    def _columns(self) -> dict:
        return {"station_m": self.stations, "max_moment_nm": self.max_moment,
                "time_max_moment_s": self.time_max_moment, "max_moment_modal_nm": self.max_moment_modal,
                "max_shear_n": self.max_shear, "time_max_shear_s": self.time_max_shear,
                "max_compression_n": self.max_compression, "time_max_compression_s": self.time_max_compression,
                "max_tension_n": self.max_tension}

    def to_dataframe(self):
        """The per-station envelope as a pandas DataFrame, one row per station (units: ``UNITS``).

        Returns
        -------
        pandas.DataFrame
            Columns ``station_m``, ``max_moment_nm``, ``time_max_moment_s``, ``max_moment_modal_nm``,
            ``max_shear_n``, ``time_max_shear_s``, ``max_compression_n``, ``time_max_compression_s``,
            ``max_tension_n``.
        """
        import pandas as pd

        return pd.DataFrame(self._columns())

    def q_alpha_dataframe(self):
        """q alpha against time as a pandas DataFrame (columns ``time_s``, ``q_alpha_pa_rad``).

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        return pd.DataFrame({"time_s": self.times, "q_alpha_pa_rad": self.q_alpha})


def loads_envelope(result, stations) -> LoadsEnvelope:
    """The loads envelope of a flight (module docstring).

    Parameters
    ----------
    result : SimulationResult
        A flight of a model built by this version (outputs ``load_fs.*``).
    stations : array_like or CoupledModel
        The model's output stations [m] (``model.output_stations``), or the model itself.

    Returns
    -------
    LoadsEnvelope
        Per-station maxima with their times, and q alpha against time.

    Raises
    ------
    ValueError
        If the result holds no force-summation loads or their count does not match the stations.
    """
    stations = np.asarray(getattr(stations, "output_stations", stations), dtype=float)
    names = {n: i for i, n in enumerate(result.output_names)}
    ns = len(stations)
    if load_fs_name("N", 0) not in names or load_fs_name("N", ns - 1) not in names or \
            load_fs_name("N", ns) in names:
        raise ValueError(f"result: expected the outputs load_fs.<component>.<k> at {ns} output stations")

    def cols(component, fn=load_fs_name):
        idx = [names.get(fn(component, k)) for k in range(ns)]
        if any(i is None for i in idx):
            return np.full((len(result.times), ns), np.nan)
        return result.outputs[:, idx]

    t = np.asarray(result.times, dtype=float)

    def peak(values):
        finite = np.where(np.isfinite(values), values, -np.inf)
        k = np.argmax(finite, axis=0)
        top = values[k, np.arange(ns)]
        return top, t[k]

    moment, t_m = peak(np.hypot(cols("My"), cols("Mz")))
    shear, t_v = peak(np.hypot(cols("Vy"), cols("Vz")))
    axial = cols("N")
    comp, t_c = peak(-axial)
    tension = np.maximum(np.nanmax(axial, axis=0), 0.0)
    modal = np.hypot(cols("My", load_name), cols("Mz", load_name))
    modal_max = np.nanmax(modal, axis=0) if np.isfinite(modal).any() else np.full(ns, np.nan)
    if "alpha_total" in names:
        q = result.outputs[:, names["dynamic_pressure"]] * np.abs(result.outputs[:, names["alpha_total"]])
        if "airspeed" in names:               # the angle-of-attack gate of SimulationResult.summary
            q = np.where(result.above_alpha_gate, q, np.nan)
    else:
        q = np.full(len(t), np.nan)
    return LoadsEnvelope(stations, moment, t_m, modal_max, shear, t_v, np.maximum(comp, 0.0), t_c, tension, t, q,
                         getattr(result, "variant", ""))


def write_envelope(result, stations, folder) -> None:
    """Write the loads envelope of ``result`` into ``folder``: ``loads_envelope.csv`` (per station),
    ``q_alpha.csv`` (against time), ``loads_envelope.json`` (:meth:`LoadsEnvelope.to_dict`) and the figure
    ``loads_envelope.png`` (rocketflex.plots.loads_envelope).

    Parameters
    ----------
    result : SimulationResult
        The flight.
    stations : array_like or CoupledModel
        The model's output stations [m], or the model.
    folder : str or Path
        An existing folder.
    """
    from pathlib import Path

    from rocketflex import files
    from rocketflex import metadata as meta_
    from rocketflex.plots import loads_envelope as plot_envelope

    folder = Path(folder)
    env = loads_envelope(result, stations)
    meta = meta_.restamp(result.file_metadata("simulation_summary"), "loads_envelope")
    for name, table, units in (("loads_envelope.csv", env.to_dataframe(), env.UNITS),
                               ("q_alpha.csv", env.q_alpha_dataframe(), {"time_s": "s", "q_alpha_pa_rad": "Pa rad"})):
        with files.atomic_path(folder / name) as tmp:
            table.to_csv(tmp, index=False, na_rep="NaN")
        meta_.write_sidecar(folder / name, meta, {"names": list(table.columns),
                                                  "units": [units.get(c, "") for c in table.columns],
                                                  "stations_m": [None] * len(table.columns)})
    files.write_json(folder / "loads_envelope.json", meta_.with_metadata(env.to_dict(), meta))
    files.savefig(plot_envelope(env), folder / "loads_envelope.png", dpi=120)
