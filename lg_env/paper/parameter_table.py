"""Print the plant parameter table as markdown: ``python -m lg_env.paper.parameter_table [FILE]``.

docs/plant/parameters.md's table is this command's output for configs/plant/paper.yaml.
"""

from __future__ import annotations

import sys

from lg_env.config import load_plant_config, markdown_table


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    try:
        config = load_plant_config(args[0] if args else None)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown_table(config))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
