"""The documentation: the site builds in strict mode, and every public parameter is documented.

As python-control's docstring test: a parameter of a function or class that ``ascentguide``
exports and its docstring does not name fails here.
"""

import doctest
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ascentguide as ag

ROOT = Path(__file__).parents[1]
SECTIONS = ("Parameters", "Attributes", "Other Parameters")


def documented_names(doc):
    """The names a numpydoc docstring's Parameters or Attributes sections document."""
    names, section = set(), None
    for line in inspect.cleandoc(doc or "").splitlines():
        if not line.strip() or line.startswith(" ") or re.fullmatch(r"-+", line):
            continue  # a description, or a section's underline
        if line in SECTIONS or line in ("Returns", "Raises", "Examples", "Notes", "See Also", "Yields"):
            section = line
        elif section in SECTIONS:  # "name : type" or "a, b : type" at the section's indent
            head = re.match(r"^\**(\w+(?:\s*,\s*\**\w+)*)\s*(?::|$)", line)
            if head:
                names.update(n.strip().lstrip("*") for n in head.group(1).split(","))
    return names


def public_signatures():
    """``(name, parameter names, docstring)`` of each function and class in ``ascentguide.__all__``."""
    for name in ag.__all__:
        obj = getattr(ag, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)) or getattr(obj, "_is_protocol", False):
            continue  # a protocol declares methods, documented each on its own
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):  # an exception class's built-in constructor
            continue
        yield name, [p for p in signature.parameters if p != "self"], obj.__doc__


def test_every_public_parameter_is_documented():
    undocumented = {
        name: missing
        for name, params, doc in public_signatures()
        if (missing := [p for p in params if p not in documented_names(doc)])
    }
    assert undocumented == {}


def test_the_docstring_check_finds_an_undocumented_parameter():
    def f(documented, forgotten):
        """What f does.

        Parameters
        ----------
        documented : int
        """

    assert documented_names(f.__doc__) == {"documented"}


def test_the_reference_page_covers_every_export():
    page = (ROOT / "docs" / "reference.md").read_text()
    shown = {line.rsplit(".", 1)[-1] for line in page.splitlines() if line.startswith("::: ")}
    assert set(ag.__all__) - {"__version__"} <= shown


@pytest.mark.parametrize(
    "name", ["within_bounds", "gap_percent", "parse_scenario", "load_scenario", "AscentProblem"]
)
def test_the_quick_examples_in_the_reference_run(name):
    obj = getattr(ag, name)
    tests = doctest.DocTestFinder(recurse=False).find(obj, name, globs={})
    results = [doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE).run(t) for t in tests]
    assert tests and all(r.failed == 0 and r.attempted > 0 for r in results)


@pytest.mark.skipif(
    subprocess.run([sys.executable, "-c", "import mkdocs, mkdocstrings"], capture_output=True).returncode,
    reason="the docs' dependencies are not installed (pip install '.[docs]')",
)
def test_the_site_builds_in_strict_mode(tmp_path):
    # strict: a broken link, a missing page or a docstring mkdocstrings cannot render fails
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert done.returncode == 0, done.stderr
    page = (tmp_path / "site" / "reference" / "index.html").read_text()
    assert 'id="ascentguide.experiments.flight.fly_case"' in page


def test_the_docs_describe_what_is_and_name_no_commit():
    # History is in CHANGELOG.md; a page that names a commit is a lab notebook's (issue 30's check)
    hashes = {
        page.name: re.findall(r"\b[0-9a-f]{7}\b", page.read_text()) for page in (ROOT / "docs").glob("*.md")
    }
    assert {k: v for k, v in hashes.items() if v} == {}


def _readme_table2(all_gaps=False):
    """The README's printed Table 2: its fuels ``{law column: [five cases]}``, the default law's gaps
    (every law's, by column, with ``all_gaps``)."""
    text = (ROOT / "README.md").read_text()
    start = text.index("case       dr_f m")
    rows = [line.split() for line in text[start:].splitlines()[1:6]]
    fuels = {
        name: [float(r[k]) for r in rows]
        for name, k in (("paper", 4), ("corr", 5), ("adapt", 6), ("track", 7))
    }
    if all_gaps:
        return {name: [float(r[k]) for r in rows] for name, k in zip(fuels, range(9, 13))}
    return fuels, [float(r[11]) for r in rows]


def test_the_guidance_page_quotes_table2s_gaps():
    gaps = _readme_table2(all_gaps=True)
    page = (ROOT / "docs" / "guidance.md").read_text()
    for name, law in (
        ("paper", "`paper`"),
        ("corr", "`correction`"),
        ("adapt", "`correction-adaptive`"),
        ("track", "`tracking`"),
    ):
        rows = [line for line in page.splitlines() if line.startswith(f"| {law} ") and " kPa |" in line]
        assert len(rows) == 1 and f"| {min(gaps[name]):+.3f} to {max(gaps[name]):+.3f} % |" in rows[0], law


def _one(values):
    return ", ".join(f"{v:.1f}" for v in values)


def test_the_readme_and_the_docs_quote_the_same_table2():
    # docs/closed_loop.md and the README's law table quote figures of the README's Table 2: each
    # quote is regenerated here from the table and must be found verbatim where it is quoted
    fuels, gaps = _readme_table2()
    saved = [t - a for t, a in zip(fuels["track"], fuels["adapt"])]
    corr = [t - c for t, c in zip(fuels["track"], fuels["corr"])]
    paper = [p - t for p, t in zip(fuels["paper"], fuels["track"])]
    more, less = [d for d in paper if d > 0], [-d for d in paper if d <= 0]
    readme, docs = (ROOT / "README.md").read_text(), (ROOT / "docs" / "closed_loop.md").read_text()
    docs = " ".join(docs.split())  # a quote may wrap
    assert f"({min(saved):.1f} to {max(saved):.1f} kg less)" in readme
    assert f"by {min(corr):.1f} to {max(corr):.1f} kg" in readme
    assert f"({_one(more)} kg), less in 4 and 5 ({_one(less)} kg)" in readme
    assert f"by {', '.join(f'{v:.1f}' for v in saved[:-1])} and {saved[-1]:.1f} kg" in docs
    assert f"within {min(gaps):.3f} to {max(gaps):.3f} %" in docs
    assert f"({', '.join(f'{v:.1f}' for v in more[:-1])} and {more[-1]:.1f} kg)" in docs
    assert f"within {max(gaps):.2f} % of the hindsight optimum" in readme


#: numbers the README quotes that no page of docs/ states, each with the test that checks it
README_ONLY = {
    "1.8": "test_the_readme_and_the_docs_quote_the_same_table2 (from the README's Table 2)",
    "20.2": "the same",
    "0.14": "the same",
    "0.036": "test_examples: the README example's printed output",
    "0.111": "the same",
}
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?![\w.])")


def _numbers(text):
    return {m.group().lstrip("+-") for m in NUMBER.finditer(text)}


def test_every_number_the_readme_quotes_is_stated_in_the_docs():
    # Issue 30: the README and the docs agree on every number both quote. Each figure of the
    # README's prose (a decimal, or three digits or more; its code blocks are the generated Table 2
    # and commands) must be stated in docs/, where its table names the command that made it, in
    # the README's Table 2, or be checked by a test named in README_ONLY.
    text = (ROOT / "README.md").read_text()
    readme = re.sub(r"```.*?```", "", text, flags=re.S)
    readme = readme.replace("casadi>=3.8.2,<3.9", "")  # the pin, not a figure
    table2 = text[text.index("case       dr_f m") :].split("```")[0]  # generated, checked above
    docs = " ".join(p.read_text() for p in (ROOT / "docs").glob("*.md")) + table2
    quoted = {n for n in _numbers(readme) if "." in n or len(n) >= 3}
    missing = quoted - _numbers(docs) - set(README_ONLY)
    assert not missing, f"README numbers no page of docs/ states: {sorted(missing)}"
    assert len(quoted) > 20  # the check reads the prose


def test_the_readme_example_gap_is_its_fuel_against_table2s_hindsight():
    readme = " ".join((ROOT / "README.md").read_text().split())
    fuel, gap = map(float, re.search(r"`fuel ([\d.]+) kg, \+([\d.]+) % above", readme).groups())
    hindsight, quoted = map(float, re.search(r"finds ([\d.]+) kg, \+([\d.]+) %", readme).groups())
    table = (ROOT / "README.md").read_text()
    row = table[table.index("case1 ") :].split()[:11]
    assert float(row[8]) == hindsight  # the hindsight column of Table 2's case 1
    assert abs(100 * (fuel / hindsight - 1) - quoted) < 1e-3  # the fuels are printed to 0.01 kg
    assert gap < quoted  # the example's own hindsight is searched from its one flight
