"""Lines per module and the longest functions of a package, read with ast (the house issue's measure).

python benchmarks/code_size.py [src/ascentguide]
"""

import ast
import sys
from pathlib import Path


def main():
    root = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parents[1] / "src" / "ascentguide")
    modules, functions = [], []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        modules.append((len(text.splitlines()), str(path.relative_to(root))))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                functions.append((node.end_lineno - node.lineno + 1, f"{path.relative_to(root)}:{node.name}"))
    print(f"total {sum(n for n, _ in modules)} lines in {len(modules)} modules")
    for n, name in sorted(modules, reverse=True)[:12]:
        print(f"{n:5d} {name}")
    print("longest functions:")
    for n, name in sorted(functions, reverse=True)[:5]:
        print(f"{n:5d} {name}")


if __name__ == "__main__":
    main()
