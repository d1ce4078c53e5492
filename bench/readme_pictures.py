"""Regenerate the README's pictures from the outputs of `make run`.

* docs/images/summary_five_cases.png: logs/fig_summary_five_cases_calibrated.png (reproduce);
* docs/images/dashboard_case5.png: logs/case5.rrd in Rerun's own web viewer, screenshot by
  ../shared/tools/rerun-screenshot (headless Chromium; `apt-get install -y chromium`).

    make run && .venv/bin/python -m bench.readme_pictures [--wait 240]
"""
import argparse
from pathlib import Path
import shutil
import subprocess
import sys

ROOT = Path(__file__).parent.parent
IMAGES = ROOT / "docs" / "images"
TOOLS = [ROOT.parent / "shared" / "tools" / "rerun-screenshot",          # beside the checkout
         ROOT.parent.parent / "shared" / "tools" / "rerun-screenshot"]   # beside a worktree's folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wait", type=float, default=240.0,
                    help="s for the viewer to load (the dashboard takes 100-240 s in headless "
                         "Chromium with software WebGL on a busy 2-core machine)")
    ap.add_argument("--tool", type=Path, help="the rerun-screenshot script (default: the first of "
                    + ", ".join(str(t) for t in TOOLS) + " that exists)")
    args = ap.parse_args(argv)
    tool = args.tool or next((t for t in TOOLS if t.exists()), TOOLS[0])
    if not tool.exists():
        sys.exit(f"readme_pictures: {tool} is missing (--tool names it)")
    IMAGES.mkdir(parents=True, exist_ok=True)
    summary = ROOT / "logs" / "fig_summary_five_cases_calibrated.png"
    rrd = ROOT / "logs" / "case5.rrd"
    for f in (summary, rrd):
        if not f.exists():
            sys.exit(f"readme_pictures: {f} is missing: run `make run` first")
    shutil.copyfile(summary, IMAGES / "summary_five_cases.png")
    subprocess.run([sys.executable, str(tool), str(rrd), str(IMAGES / "dashboard_case5.png"),
                    "--wait", str(args.wait), "--rerun", str(ROOT / ".venv" / "bin" / "rerun")],
                   check=True)
    print(f"written: {IMAGES / 'summary_five_cases.png'}, {IMAGES / 'dashboard_case5.png'}")


if __name__ == "__main__":
    main()
