"""Stability map of a rotor (a paper case or ``--rotor FILE``) over one or two parameters
(``study map``).

Parameters (``--vary name=values[,name=values]``, values 'start:stop:step' or 'a,b,c'):
geometry and flow -- mach, stagger (deg), gap (chords), x0 (elastic axis, chords from the LE),
spacing (alternate spacing detuning d); structure -- freq (alternate frequency detuning delta,
high set as the rotor's), mu (mass ratio), g (structural damping).  The others keep the rotor's
values (per blade where the file gives them per blade).  A bending-torsion rotor also takes
bending_ratio (omega_h/omega_alpha: every blade's bending frequency is that times its torsion
frequency, so a torsion detuning carries to the bending; without it the bending frequencies stay
the file's) and x_alpha (centre of gravity aft of the elastic axis on the semichord, every
blade, |x_alpha| < r_alpha); g stays the torsion damping (g_h as the file), mu sets both masses.
A torsion rotor refuses those two (one line, exit 2); its map keeps the torsion schema, a
bending-torsion rotor's adds critical_bending_share (the critical mode's energy in bending).  Per point: the least damping over the k range (k-method, kernel.py), its k, the dominant
IBPA of that critical mode, and the flutter boundary k's (zero crossings of the least-stable d(k),
linear between grid points).  Points sharing a geometry share one table (computed once, as tasks,
kept in the on-disk cache); one task evaluates all the structures of a geometry.  Results go to a
Zarr store point by point (``points.zarr``, resumable), then to an xarray Dataset (``map.zarr``,
CF-style attributes) and a heat map.
"""
from dataclasses import dataclass, field, replace
from itertools import product
from pathlib import Path
import sys

import numpy as np

from ..aero.tables import SWEEP_DISC
from ..cases import CALIBRATED
from ..ranges import parse_values
from ..rotor import BendingTorsionStructure, RotorStructure
from .cluster import start_study, task_id
from ..errors import ClusterLost, IOFault
from .common import DEFAULT_OUT, alternate_pattern, k_grid, k_values, stopped, study_rotor
from .kernel import boundaries, kernel_terms, least_damping
from .store import GridStore, io_fault, write_text
from .tables import Tables

N_BOUNDARIES = 4
MAX_POINTS = 10 ** 5

# name: (long name, units, kind)  kind: 'aero' changes the table, 'structure' does not
PARAMETERS = {
    "mach": ("relative inlet Mach number", "1", "aero"),
    "stagger": ("stagger angle", "degree", "aero"),
    "gap": ("gap to chord ratio along the leading-edge locus", "1", "aero"),
    "x0": ("elastic axis position from the leading edge, in chords", "1", "aero"),
    "spacing": ("alternate spacing detuning d (gaps s(1-d), s(1+d))", "1", "aero"),
    "freq": ("alternate frequency detuning delta (1 +- delta/2)", "1", "structure"),
    "mu": ("mass ratio m/(pi rho b^2)", "1", "structure"),
    "g": ("structural damping g", "1", "structure"),
    "bending_ratio": ("bending to torsion frequency ratio omega_h/omega_alpha of every blade", "1",
                      "bending"),
    "x_alpha": ("centre of gravity aft of the elastic axis, on the semichord", "1", "bending"),
}
BENDING_RATIO_MAX = 1000.0


@dataclass
class MapResult:
    case: int | None                # the paper case, None for a rotor file
    names: tuple
    values: tuple                   # coordinate arrays
    least_damping: np.ndarray       # shape of the grid
    least_k: np.ndarray
    critical_ibpa_deg: np.ndarray
    boundary_k: np.ndarray          # grid shape + (N_BOUNDARIES,), NaN-padded
    design: dict                    # the paper case's value of each parameter
    critical_bending_share: np.ndarray | None = None   # bending-torsion: grid shape; else None
    dataset: object = None          # xarray.Dataset
    out: Path | None = None
    files: list = field(default_factory=list)
    rotor: str = ""                 # the base rotor's name

    @property
    def label(self) -> str:
        return f"case {self.case}" if self.case is not None else self.rotor
    points_computed: int = 0
    points_reused: int = 0
    tables_computed: int = 0        # k solves (not found in the on-disk cache)
    cluster: str = ""

    def as_json(self):
        d = self.least_damping
        return {"study": "map", "case": self.case, "rotor": self.rotor,
                "parameters": list(self.names),
                "shape": list(d.shape), "design_point": self.design,
                "least_damping": {"min": float(np.nanmin(d)), "max": float(np.nanmax(d))},
                "unstable_fraction": float(np.mean(d > 0)),
                "points_computed": self.points_computed, "points_reused": self.points_reused,
                "k_solves": self.tables_computed, "cluster": self.cluster,
                "files": [str(p) for p in self.files],
                "convention": "d > 0 unstable; least damping = largest least-stable d over k"}


def parse_vary(vary) -> dict:
    """'mach=1.1:1.4:0.02,gap=0.7,0.8' (or a dict) -> {name: values}; 1 or 2 parameters."""
    if isinstance(vary, dict):
        items = {str(k): v for k, v in vary.items()}
    else:
        items, name = {}, None
        for tok in str(vary).split(","):
            tok = tok.strip()
            if "=" in tok:
                name, text = (x.strip() for x in tok.split("=", 1))
                if name in items:
                    raise ValueError(f"--vary: parameter '{name}' given twice")
                items[name] = text
            elif name is None or not tok:
                raise ValueError(f"--vary: expected name=values[,name=values], got '{vary}'")
            else:
                items[name] += "," + tok
    if not 1 <= len(items) <= 2:
        raise ValueError(f"--vary takes one or two parameters, got {len(items)}")
    out = {}
    for name, v in items.items():
        if name not in PARAMETERS:
            raise ValueError(f"--vary: unknown parameter '{name}' (one of {', '.join(PARAMETERS)})")
        vals = _decimal_values(v, parse_values(v, f"--vary {name}")) if isinstance(v, str) \
            else np.atleast_1d(np.asarray(v, dtype=float))
        if vals.size < 1 or not np.all(np.isfinite(vals)):
            raise ValueError(f"--vary {name}: need finite values, got {v!r}")
        if np.unique(vals).size != vals.size:
            raise ValueError(f"--vary {name}: values must be distinct")
        out[name] = np.sort(vals)
    return out


def _decimal_values(text, vals) -> np.ndarray:
    """The values of 'start:stop:step' as the user wrote them: start + i step in decimal, each
    then the float nearest to it (float(Decimal)), so that 1.1:1.2:0.02 gives 1.14 itself, not
    1.1 + 2 * 0.02 = 1.1400000000000001, and ds.sel(mach=1.14) finds it.  vals: parse_values'
    (which checked the text and gives the count)."""
    from decimal import Decimal, InvalidOperation

    parts = str(text).strip().split(":")
    if len(parts) != 3:
        return vals                        # a list: float(text) of each is the user's value
    try:
        start, _, step = (Decimal(x.strip()) for x in parts)
    except InvalidOperation:
        return vals
    return np.array([float(start + step * i) for i in range(vals.size)])


def _one(a) -> float:
    """A per-blade array's single value (its mean if the blades differ)."""
    return float(a[0]) if np.all(a == a[0]) else float(np.mean(a))


def design_values(rotor) -> dict:
    """The rotor's value of each parameter (freq: its alternate detuning, NaN if its
    frequencies are no alternate pattern)."""
    c, st = rotor.cascade, rotor.structure
    alt = alternate_pattern(st.freq_ratio)
    out = {"mach": c.mach, "stagger": c.stagger_deg, "gap": c.gap, "x0": c.x0,
           "spacing": abs(c.spacing_detuning), "freq": np.nan if alt is None else alt[0],
           "mu": _one(st.mass_ratio), "g": _one(st.damping)}
    if st.dofs == 2:
        out.update(bending_ratio=_one(st.bending_freq_ratio / st.freq_ratio),
                   x_alpha=_one(st.x_alpha))
    return out


def check_bending_axes(axes: dict, rotor):
    """--vary bending_ratio / x_alpha: a bending-torsion rotor's, within their ranges
    (ValueError, one line, otherwise)."""
    for name, vals in axes.items():
        if PARAMETERS[name][2] != "bending":
            continue
        if rotor.dofs == 1:
            others = ", ".join(n for n, v in PARAMETERS.items() if v[2] != "bending")
            raise ValueError(f"--vary {name} needs a bending-torsion rotor (--rotor FILE with "
                             f"[structure] model = \"bending-torsion\"); a torsion rotor takes "
                             f"{others}")
        if name == "bending_ratio" and not (vals.min() > 0 and vals.max() <= BENDING_RATIO_MAX):
            raise ValueError(f"--vary bending_ratio must be in (0, {BENDING_RATIO_MAX:g}], got "
                             f"{vals.min():g}..{vals.max():g}")
        r = float(np.min(rotor.structure.r_alpha))
        if name == "x_alpha" and not np.abs(vals).max() < r:
            raise ValueError(f"--vary x_alpha must be in (-{r:.6g}, {r:.6g}) (|x_alpha| < "
                             f"r_alpha), got {vals.min():g}..{vals.max():g}")


def point_model(rotor, point: dict):
    """(Cascade, RotorStructure) of the rotor with the point's parameter values; what the point
    does not vary stays the rotor's own (per blade where it is)."""
    c, st, n = rotor.cascade, rotor.structure, rotor.n_blades
    v = {**design_values(rotor), **point}
    sign = -1.0 if c.spacing_detuning < 0 else 1.0
    cascade = replace(c, mach=float(v["mach"]), stagger_deg=float(v["stagger"]),
                      gap=float(v["gap"]), x0=float(v["x0"]),
                      spacing_detuning=sign * float(v["spacing"]))
    freq = st.freq_ratio
    if "freq" in point:
        alt = alternate_pattern(freq)
        high = alt[1] if alt is not None and alt[0] > 0 else "odd"
        freq = RotorStructure.alternate(n, float(point["freq"]), high).freq_ratio
    mass = np.full(n, float(point["mu"])) if "mu" in point else st.mass_ratio
    damping = np.full(n, float(point["g"])) if "g" in point else st.damping
    torsion = RotorStructure(mass, st.r_alpha, freq, damping)
    if st.dofs == 1:
        return cascade, torsion
    bending = float(point["bending_ratio"]) * freq if "bending_ratio" in point \
        else st.bending_freq_ratio
    x_alpha = np.full(n, float(point["x_alpha"])) if "x_alpha" in point else st.x_alpha
    return cascade, BendingTorsionStructure.from_torsion(torsion, bending, x_alpha,
                                                          st.bending_damping)


def evaluate_geometry(table, structures) -> list:
    """Task: per structure (least damping, its k, critical IBPA, boundary k's) on one table;
    a bending-torsion structure's tuple ends with the critical mode's bending share."""
    out = []
    for s in structures:
        inertia, freq, g = kernel_terms(s)
        r = least_damping(table, inertia, freq[None], g)
        out.append((float(r.damping[0]), float(r.k[0]), float(r.mode_ibpa_deg[0]),
                    boundaries(table.k_paper, r.curve[0], N_BOUNDARIES)[0])
                   + (() if r.bending_share is None else (float(r.bending_share[0]),)))
    return out


def study_map(case=1, vary="mach=1.1:1.4:0.02,gap=0.7:0.9:0.02", k="0.9:1.3:0.01", out=None,
              resume=False, scheduler=None, workers=None, params=CALIBRATED, disc=SWEEP_DISC,
              plot=True, runner=None, on_point=None, cache_dir="default", progress=None,
              rotor=None) -> MapResult:
    """Stability map of `rotor` (default paper case `case` with `params`; module docstring);
    results under `out` (default logs/studies/map-<case<N> or the rotor file's name>)."""
    rotor, tag, case = study_rotor(rotor, case, params)
    n = rotor.n_blades
    ks = k_values(k)
    axes = parse_vary(vary)
    check_bending_axes(axes, rotor)
    names = tuple(axes)
    shape = tuple(axes[n].size for n in names)
    if int(np.prod(shape)) > MAX_POINTS:
        raise ValueError(f"--vary: the grid has {int(np.prod(shape))} points, at most {MAX_POINTS}")
    models, groups = {}, {}
    for index in product(*(range(n) for n in shape)):
        point = {n: float(axes[n][i]) for n, i in zip(names, index)}
        try:
            cascade, structure = point_model(rotor, point)
        except ValueError as exc:
            where = ", ".join(f"{n} = {v:g}" for n, v in point.items())
            raise ValueError(f"--vary: {where} is outside the model: {exc}") from None
        models[index] = (cascade, structure)
        groups.setdefault(cascade, []).append(index)
    out = Path(out) if out is not None else DEFAULT_OUT / f"map-{tag}"
    config = {"study": "map", "rotor": rotor.as_dict(), "vary": {n: axes[n] for n in names},
              "k": ks, "disc": disc.__dict__}
    runner, own, out = start_study(out, config, resume, scheduler, workers, progress, runner)
    variables = {"least_damping": ((), "f8"), "least_k": ((), "f8"),
                 "critical_ibpa": ((), "f8"), "boundary_k": ((N_BOUNDARIES,), "f8")}
    bending = rotor.dofs == 2
    if bending:
        variables["critical_bending_share"] = ((), "f8")
    store = GridStore(out / "points.zarr", shape, variables, resume)
    done = store.done()
    todo = {c: idx for c, idx in groups.items() if not all(done[i] for i in idx)}
    computed = 0
    n_done = int(done.sum())
    try:
        tables = Tables(runner, n, disc, lambda c: k_grid(c, ks, 1.0, n), 1.0, cache_dir,
                        rotor.dofs)
        futures, which = [], {}
        for cascade, idx in todo.items():
            f = runner.submit(evaluate_geometry, tables.future(cascade), [models[i][1] for i in idx],
                              name="map-geometry")
            futures.append(f)
            which[task_id(f)] = cascade
        for f, res in runner.as_completed(futures):
            cascade = which[task_id(f)]
            chunks = tables.chunk_futures(cascade)
            if chunks:
                tables.store(cascade, runner.results(chunks))
            for i, (d, kk, ibpa, bk, *share) in zip(groups[cascade], res):
                values = {"least_damping": d, "least_k": kk, "critical_ibpa": ibpa, "boundary_k": bk}
                if bending:
                    values["critical_bending_share"] = share[0]
                store.write(i, values)
            computed += len(groups[cascade])
            n_done += len(groups[cascade])
            if on_point:
                on_point(n_done, int(np.prod(shape)))
        k_solves = tables.computed
    except (ClusterLost, IOFault, KeyboardInterrupt) as exc:
        # what is on disk: a signal between a point's write and its count left them apart
        raise stopped(exc, int(store.done().sum()), int(np.prod(shape)), "points", out) from None
    finally:
        if own:
            runner.close()
    result = MapResult(case, names, tuple(axes[n] for n in names), store.read("least_damping"),
                       store.read("least_k"), store.read("critical_ibpa"), store.read("boundary_k"),
                       {p: float(design_values(rotor)[p]) for p in names}, out=out,
                       points_computed=computed, points_reused=int(np.prod(shape)) - computed,
                       tables_computed=k_solves, cluster=runner.description)
    result.rotor = rotor.name
    if bending:
        result.critical_bending_share = store.read("critical_bending_share")
    result.dataset = to_dataset(result, ks, rotor, disc)
    path = out / "map.zarr"
    with io_fault(f"writing {path}", f"the points are kept in {out / 'points.zarr'}; "
                                     "--resume writes it again"):
        # consolidated: one metadata read on open (xarray warns on every open otherwise); in
        # Zarr 3 that is zarr-python's extension (it says so in a warning: not for users)
        import warnings
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Consolidated metadata is currently not part",
                                    UserWarning)
            result.dataset.to_zarr(path, mode="w", consolidated=True)
    result.files.append(path)
    import json
    result.files.append(write_text(out / "summary.json",
                                   json.dumps(result.as_json(), indent=1, default=float)))
    if plot:
        from .plots import map_figure
        with io_fault(f"writing {out / 'map.png'}"):
            result.files.append(map_figure(result, out / "map.png"))
    return result


def to_dataset(result: MapResult, ks, rotor, disc):
    """xarray Dataset: dimensions named after the parameters, CF-style attributes."""
    import xarray as xr

    dims = list(result.names)
    coords = {n: (n, v, {"long_name": PARAMETERS[n][0], "units": PARAMETERS[n][1]})
              for n, v in zip(result.names, result.values)}
    coords["boundary"] = ("boundary", np.arange(N_BOUNDARIES),
                          {"long_name": "index of the zero crossing of the least-stable d(k)",
                           "units": "1"})
    nondim = "1"
    data = {
        "least_damping": (dims, result.least_damping, {
            "long_name": "least damping over the k range: largest least-stable k-method d",
            "units": nondim, "comment": "d = Re(i omega/omega_0) of paper eq. 8; d > 0 unstable"}),
        "least_k": (dims, result.least_k, {
            "long_name": "reduced frequency (paper's k) of the least damping", "units": nondim}),
        "critical_ibpa": (dims, result.critical_ibpa_deg, {
            "long_name": "dominant interblade phase angle of the critical mode", "units": "degree",
            "comment": "> 0 forward travelling (conventions.py)"}),
        "flutter_boundary_k": (dims + ["boundary"], result.boundary_k, {
            "long_name": "reduced frequencies (paper's k) where the least-stable d crosses 0",
            "units": nondim, "comment": "NaN: no further crossing; linear between grid points"}),
    }
    if result.critical_bending_share is not None:
        data["critical_bending_share"] = (dims, result.critical_bending_share, {
            "long_name": "kinetic-energy fraction in bending of the critical mode",
            "units": "1", "comment": "sum_h 4 mu |h|^2 / sum m |q|^2; bending-torsion rotor"})
    attrs = {"Conventions": "CF-1.10", "title": f"stability map of {result.label}",
             "institution": "detune_sim", "source": "detune_sim study map (k-method, paper eq. 8)",
             "references": "README 'Studies'", "case": result.case,
             "k_range": [float(ks[0]), float(ks[-1])], "k_points": int(ks.size),
             "design_point": _json(result.design), "parameters_fixed": _json(rotor.as_dict()),
             "discretisation": _json(disc.__dict__),
             "history": "created by detune-sim study map"}
    if result.critical_bending_share is not None:
        attrs["model"] = "bending-torsion"
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _json(d) -> str:
    """An attribute holding a mapping: JSON text (netCDF/Zarr attributes are flat)."""
    import json
    return json.dumps(d, sort_keys=True, default=lambda v: v.tolist() if hasattr(v, "tolist")
                      else str(v))


def print_summary(result, file=sys.stdout):
    d = result.least_damping
    print(f"# {result.label}: map over {' x '.join(f'{n} ({v.size})' for n, v in zip(result.names, result.values))}; "
          f"least damping {np.nanmin(d):+.3e} .. {np.nanmax(d):+.3e}, unstable at {np.mean(d > 0):.0%} "
          f"of the points", file=file)
    print(f"# {result.points_computed} point(s) computed, {result.points_reused} reused, "
          f"{result.tables_computed} k solve(s); {result.cluster}", file=file)
    for p in result.files:
        print(f"written: {p}", file=file)
