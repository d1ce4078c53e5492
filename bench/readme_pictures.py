"""Regenerate the README's pictures from the outputs of `make run`.

* docs/images/summary_five_cases.png: logs/fig_summary_five_cases_calibrated.png (reproduce);
* docs/images/dashboard_case5.png: logs/case5.rrd in Rerun's own web viewer, screenshot by
  ../shared/tools/rerun-screenshot (headless Chromium; `apt-get install -y chromium`).

    make run && .venv/bin/python -m bench.readme_pictures [--wait 75]
"""
import argparse
from pathlib import Path
import shutil
import subprocess
import sys

ROOT = Path(__file__).parent.parent
IMAGES = ROOT / "docs" / "images"
TOOL = ROOT.parent / "shared" / "tools" / "rerun-screenshot"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wait", type=float, default=75.0, help="s for the viewer to load")
    args = ap.parse_args(argv)
    IMAGES.mkdir(parents=True, exist_ok=True)
    summary = ROOT / "logs" / "fig_summary_five_cases_calibrated.png"
    rrd = ROOT / "logs" / "case5.rrd"
    for f in (summary, rrd):
        if not f.exists():
            sys.exit(f"readme_pictures: {f} is missing: run `make run` first")
    shutil.copyfile(summary, IMAGES / "summary_five_cases.png")
    subprocess.run([sys.executable, str(TOOL), str(rrd), str(IMAGES / "dashboard_case5.png"),
                    "--wait", str(args.wait), "--rerun", str(ROOT / ".venv" / "bin" / "rerun")],
                   check=True)
    print(f"written: {IMAGES / 'summary_five_cases.png'}, {IMAGES / 'dashboard_case5.png'}")


if __name__ == "__main__":
    main()
