"""Tables of the reproduction: terminal text, Markdown and JSON."""
import json
from pathlib import Path

import numpy as np

from .reproduce import PAPER


def _iv(iv):
    return ", ".join(f"{a:.3f}-{b:.3f}" for a, b in iv) if iv else "stable"


def case_table(rep) -> list:
    rows = [["case", "unstable k (model)", "unstable k (paper)", "d at k=1", "IBPA", "adj. phase",
             "wave", "worst d (at k)"]]
    for c in rep.cases:
        d = c.design
        rows.append([str(c.case), _iv(c.unstable_k), _iv(PAPER[c.case]["unstable_k"]),
                     f"{d.damping:+.2e}", f"{d.ibpa_deg:+.0f}", f"{d.adjacent_phase_deg:+.1f}", d.wave,
                     f"{c.min_damping:+.2e} ({c.min_damping_k:.3f})"])
    return rows


def text(rep) -> str:
    rows = case_table(rep)
    width = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"== {rep.params.label} ({rep.params.provenance})"]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, width)) for r in rows]
    lines.append("")
    for r in rep.comparison:
        lines.append(f"[{r['verdict']:7}] {r['claim']}: paper {r['paper']}; model {r['model']}"
                     + (f" ({r['detail']})" if r["detail"] else ""))
    return "\n".join(lines)


def markdown(rep) -> str:
    rows = case_table(rep)
    out = [f"## {rep.params.label}", "", f"Parameters: `{json.dumps(rep.params.as_dict())}`", "",
           "| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    out += ["", "| claim | paper | model | verdict |", "|---|---|---|---|"]
    out += [f"| {r['claim']} | {r['paper']} | {r['model']} | {r['verdict']}"
            + (f" ({r['detail']})" if r["detail"] else "") + " |" for r in rep.comparison]
    return "\n".join(out) + "\n"


def write(reps, outdir: Path, header: str) -> list:
    """logs/reproduce.json (the first parameter set at top level, all under 'runs') and .md."""
    first = reps[0].as_json()
    data = dict(first, runs=[r.as_json() for r in reps], note=header)
    jpath, mpath = outdir / "reproduce.json", outdir / "reproduce.md"
    jpath.write_text(json.dumps(data, indent=1, default=_json_default))
    mpath.write_text(f"# Reproduction of the paper's five cases\n\n{header}\n\n"
                     + "\n".join(markdown(r) for r in reps))
    return [jpath, mpath]


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o))
