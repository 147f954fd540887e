"""Regenerate docs/scenario-schema.md from the schema declarations in twin/config/.

    cd <repo> && python scripts/generate_schema_docs.py        # writes the page
    python scripts/generate_schema_docs.py --check             # exit 1 if the page is stale

tests/test_schema.py fails when the committed page differs from the generated one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.config.schema import reference_page
from twin.io import write_text

PAGE = Path(__file__).resolve().parent.parent / "docs" / "scenario-schema.md"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="only compare; exit 1 when stale")
    p.add_argument("--out", type=Path, default=PAGE, help=f"page to write [{PAGE}]")
    args = p.parse_args(argv)
    text = reference_page()
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        if current != text:
            print(f"{args.out} is stale; run scripts/generate_schema_docs.py", file=sys.stderr)
            return 1
        return 0
    write_text(args.out, text)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
