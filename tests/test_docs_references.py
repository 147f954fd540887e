"""Every reference in the shipped text points at something a user of this repository has.

Shipped text: README.md, docs/ (Markdown, and the committed reproduction report), and the
code, scenarios, model and tests (twin/, scripts/, tests/, models/, pyproject.toml).

Rules checked here:

- no pointer outside the repository: the paper's working notes (the steering repo's paper folder, an
  ``ERRATA.md``, "ERRATA n"), numbered sections of outside reports ("§ n"), "the prototype",
  tracker issues ("issue n"), the project's internal notes (FACTS, STYLE.md, ...) or absolute
  paths of a development machine;
- a citation of the errata reads "errata E<n>" (code, messages) or links
  ``docs/errata.md#e<n>`` (Markdown: ``errata.md#e<n>`` relative to docs/), and every cited
  entry has its anchor ``<a id="e<n>">`` in docs/errata.md;
- a repository path (``twin/...``, ``docs/...``, ``scripts/...``, ``tests/...``,
  ``models/...``, ``.ci/...``) in code, or in backticks or a link in Markdown, exists (a glob
  must match something; ``file.py::test_name`` must define that test; ``file.md#anchor`` must
  have that anchor);
- in Markdown, a backticked ``twin.module.name`` imports without a deprecation warning, and a
  backticked ``test_...`` name is defined in some test file.
"""

from __future__ import annotations

import glob
import importlib
import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ERRATA = ROOT / "docs" / "errata.md"
THIS = Path(__file__).resolve()

#: Text a user of the repository cannot follow; each pattern with what it stands for.
FORBIDDEN = (
    (re.compile(r"shared\W{0,3}paper|\.\./shared"), "the paper's working notes outside the repo"),
    (re.compile(r"ERRATA"), "the outside errata notes (cite errata E<n> / docs/errata.md#e<n>)"),
    (re.compile(r"§\s*\d"), "a numbered section of an outside report"),
    (re.compile(r"synthesis (?:report|notes)", re.IGNORECASE), "the outside synthesis notes"),
    (re.compile(r"\bprototype", re.IGNORECASE), "the outside prototype"),
    (re.compile(r"\bissues?\s+#?\d+", re.IGNORECASE), "a tracker issue"),
    (re.compile(r"closing notes?", re.IGNORECASE), "an issue's closing notes"),
    (re.compile(r"\bFACTS\b|\b(?:STYLE|COMMON|LAYOUT)\.md"), "the project's internal notes"),
    (re.compile(r"/work/|/home/\w"), "a path on a development machine"),
)

#: Citations of docs/errata.md: "errata E5", "errata E18-E20", "errata.md#e5".
CITATION = re.compile(r"errata\s+E(\d+)(?:\s*[-–]\s*E?(\d+))?", re.IGNORECASE)
LINK_CITATION = re.compile(r"errata\.md#e\d+(?:(?:, | to | and )#e\d+)*")
ANCHOR = re.compile(r'<a id="([\w-]+)"></a>')

#: A repository path; the look-behind keeps "twin-runs/..." and "a/twin/b" out, the
#: look-ahead the Gymnasium environment ids ("twin/FlexJoint-v0"), which are not paths.
REPO_PATH = re.compile(
    r"(?<![\w./-])((?:twin(?!/FlexJoint)|docs|scripts|tests|models|examples|\.ci)"
    r"/[\w./*{},<>-]*)"
    r"(?:::(\w+))?")
MD_CODE = re.compile(r"`([^`\n]+)`")
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
DOTTED = re.compile(r"^twin(?:\.\w+)+$")
TEST_NAME = re.compile(r"^test_\w+$")


def _files(*patterns: str) -> list[Path]:
    out = set()
    for pattern in patterns:
        out.update(p for p in ROOT.glob(pattern) if p.is_file() and "__pycache__" not in p.parts)
    return sorted(out)


def markdown_files() -> list[Path]:
    return _files("README.md", "docs/**/*.md")


def code_files() -> list[Path]:
    files = _files("twin/**/*.py", "twin/**/*.toml", "twin/**/*.xml", "scripts/**/*.py",
                   "tests/**/*.py", "models/**/*.xml", "pyproject.toml", ".ci/*")
    return [p for p in files if p != THIS]


def report_files() -> list[Path]:
    return _files("docs/**/*.json", "docs/**/*.html")


def _rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def _lines(p: Path):
    for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        yield f"{_rel(p)}:{i}", line


def errata_anchors() -> set[str]:
    return set(ANCHOR.findall(ERRATA.read_text(encoding="utf-8")))


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def md_anchors(p: Path) -> set[str]:
    text = p.read_text(encoding="utf-8")
    heads = {_slug(m) for m in re.findall(r"^#+\s+(.*)$", text, flags=re.MULTILINE)}
    return heads | set(ANCHOR.findall(text))


def _expand(path: str) -> list[str]:
    """Glob patterns of a written path: {a,b} alternatives, <name> and ... placeholders."""
    path = path.rstrip(".,;:")
    path = re.sub(r"<[^>]*>", "*", path).replace("...", "*")
    m = re.search(r"\{([^{}]*)\}", path)
    if m:
        return [q for alt in m.group(1).split(",")
                for q in _expand(path[:m.start()] + alt + path[m.end():])]
    return [path]


def path_problem(path: str, test: str | None, base: Path = ROOT) -> str | None:
    """Why ``path`` (relative to ``base``) does not point at something, or None."""
    target, _, anchor = path.partition("#")
    patterns = _expand(target)
    hits = [Path(h) for pat in patterns for h in glob.glob(str(base / pat))]
    if not hits:
        return f"{path} does not exist"
    if test is not None:
        text = hits[0].read_text(encoding="utf-8") if hits[0].is_file() else ""
        if not re.search(rf"^\s*def {re.escape(test)}\b", text, flags=re.MULTILINE):
            return f"{target} defines no {test}"
    if anchor and hits[0].suffix == ".md" and anchor not in md_anchors(hits[0]):
        return f"{target} has no anchor #{anchor}"
    return None


# ----------------------------------------------------------------------------------------
# the rules
# ----------------------------------------------------------------------------------------
def test_no_reference_points_outside_the_repository():
    bad = []
    for p in [*markdown_files(), *code_files(), *report_files()]:
        for where, line in _lines(p):
            for pattern, what in FORBIDDEN:
                m = pattern.search(line)
                if m:
                    bad.append(f"{where}: {m.group(0)!r} ({what})")
    assert not bad, "references a user cannot follow:\n" + "\n".join(bad)


def test_errata_anchors_are_numbered_stably():
    anchors = ERRATA.read_text(encoding="utf-8")
    ids = ANCHOR.findall(anchors)
    numbers = [int(i[1:]) for i in ids if re.fullmatch(r"e\d+", i)]
    assert numbers == list(range(1, len(numbers) + 1)), "E1, E2, ... in order, none missing"
    assert len(numbers) >= 20
    for n in numbers:  # each anchor sits on its entry's heading
        assert re.search(rf'<a id="e{n}"></a>\n### E{n}\. ', anchors), f"E{n}"


def test_every_errata_citation_has_its_anchor():
    anchors = errata_anchors()
    assert anchors, "docs/errata.md has no anchors"
    bad, seen = [], 0
    for p in [*markdown_files(), *code_files(), *report_files()]:
        for where, line in _lines(p):
            cited = []
            for m in CITATION.finditer(line):
                lo = int(m.group(1))
                hi = int(m.group(2)) if m.group(2) else lo
                cited.extend(range(lo, hi + 1))
            for m in LINK_CITATION.finditer(line):
                nums = [int(n) for n in re.findall(r"#e(\d+)", m.group(0))]
                if " to " in m.group(0):  # "#e18 to #e20"
                    nums = list(range(nums[0], nums[-1] + 1))
                cited.extend(nums)
            seen += len(cited)
            bad.extend(f"{where}: E{n}" for n in cited if f"e{n}" not in anchors)
    assert not bad, "citations of missing errata entries:\n" + "\n".join(bad)
    assert seen > 20  # the scan finds the citations (it would pass vacuously otherwise)


def test_repository_paths_in_code_exist():
    bad, seen = [], 0
    for p in code_files():
        for where, line in _lines(p):
            for m in REPO_PATH.finditer(line):
                seen += 1
                why = path_problem(m.group(1), m.group(2))
                if why:
                    bad.append(f"{where}: {why}")
    assert not bad, "paths that do not exist:\n" + "\n".join(bad)
    assert seen > 5


#: A paragraph that names the old, deprecated import paths on purpose.
OLD_PATHS_NOTE = re.compile(r"deprecat|before this layout|old import path", re.IGNORECASE)


def _md_references(p: Path):
    """(where, reference, base folder, paragraph) of backticked spans and link targets."""
    text = p.read_text(encoding="utf-8")
    start = 0
    for par in text.split("\n\n"):
        first = text.count("\n", 0, start) + 1
        for k, line in enumerate(par.splitlines()):
            where = f"{_rel(p)}:{first + k}"
            for m in MD_CODE.finditer(line):
                yield where, m.group(1), ROOT, par
            for m in MD_LINK.finditer(line):
                yield where, m.group(1), p.parent, par
        start += len(par) + 2


def test_markdown_paths_links_and_anchors_exist():
    bad, seen = [], 0
    for p in markdown_files():
        for where, ref, base, _par in _md_references(p):
            if base is not ROOT:  # a link target, relative to the file
                if re.match(r"^[a-z]+:", ref):
                    continue
                seen += 1
                if ref.startswith("#"):
                    if ref[1:] not in md_anchors(p):
                        bad.append(f"{where}: no anchor {ref}")
                    continue
                why = path_problem(ref, None, base)
            else:
                m = REPO_PATH.fullmatch(ref.split()[0]) if ref.split() else None
                if m is None:
                    continue
                seen += 1
                why = path_problem(m.group(1), m.group(2))
            if why:
                bad.append(f"{where}: {why}")
    assert not bad, "dangling paths, links or anchors:\n" + "\n".join(bad)
    assert seen > 20


def _resolve(dotted: str) -> str | None:
    """Why ``twin.a.b`` cannot be imported (or its attribute found) cleanly, or None."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        name = ".".join(parts[:cut])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", DeprecationWarning)
                obj = importlib.import_module(name)
        except DeprecationWarning as e:
            return f"{name} is deprecated ({e})"
        except ModuleNotFoundError as e:
            if e.name and not e.name.startswith("twin"):
                return None  # an optional dependency is missing here: not the doc's fault
            continue
        # a shim imported earlier in the session no longer warns: its docstring still says so
        doc = (obj.__doc__ or "").lstrip()
        if doc.startswith("Deprecated import path"):
            return f"{name} is deprecated ({doc.splitlines()[0]})"
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return f"{name} has no {'.'.join(parts[cut:])}"
            obj = getattr(obj, attr)
        return None
    return f"{dotted} does not import"


def _test_names() -> set[str]:
    names = set()
    for p in _files("tests/**/*.py"):
        names.update(re.findall(r"^\s*def (test_\w+)", p.read_text(encoding="utf-8"),
                                flags=re.MULTILINE))
    return names


def test_markdown_api_names_and_test_names_exist():
    tests = _test_names()
    bad, seen = [], 0
    for p in markdown_files():
        for where, ref, base, par in _md_references(p):
            if base is not ROOT:
                continue
            if DOTTED.match(ref):
                seen += 1
                why = _resolve(ref)
                if why and "deprecated" in why and OLD_PATHS_NOTE.search(par):
                    continue  # named as an old path, on purpose
                if why:
                    bad.append(f"{where}: {why}")
            elif TEST_NAME.match(ref):
                seen += 1
                if ref not in tests:
                    bad.append(f"{where}: no test named {ref}")
    assert not bad, "API or test names that do not exist:\n" + "\n".join(bad)
    assert seen > 20


# ----------------------------------------------------------------------------------------
# the checker itself
# ----------------------------------------------------------------------------------------
def test_checker_flags_what_it_should(tmp_path):
    """Negative controls: each rule fires on a made-up bad reference."""
    assert path_problem("docs/xyz.md", None) == "docs/xyz.md does not exist"
    assert path_problem("docs/errata.md#e999", None) == "docs/errata.md has no anchor #e999"
    assert path_problem("docs/errata.md#e1", None) is None
    assert path_problem("tests/test_errata.py", "test_nothing_like_this") is not None
    assert path_problem("twin/{errors,nothing}.py", None) is None  # one alternative exists
    assert path_problem("scripts/*.py", None) is None
    assert "e999" not in errata_anchors()
    assert _resolve("twin.errors.TwinError") is None
    assert _resolve("twin.errors.NoSuchThing") is not None
    lines = ["see " + "shared" + "/paper/ERRATA.md", "ERRATA 5", "REPORT §5",
             "the prototype's gains", "(issue 7)", "see FACTS", "/work/wt/x"]
    for line in lines:
        assert any(pat.search(line) for pat, _ in FORBIDDEN), line
    assert OLD_PATHS_NOTE.search("The import paths before this layout (`twin.params`)")
    assert _resolve("twin.params") is not None  # a shim: flagged unless named as old
    fine = ["errata E5", "docs/errata.md#e5", "Sec. V", "twin-runs/simulate/paper-ah/"]
    for line in fine:
        assert not any(pat.search(line) for pat, _ in FORBIDDEN), line
    assert REPO_PATH.search("twin-runs/simulate/x") is None
    assert [int(m.group(1)) for m in CITATION.finditer("errata E18-E20, errata E3")] == [18, 3]
    assert LINK_CITATION.search("see docs/errata.md#e14, #e18 and more").group(0) == (
        "errata.md#e14, #e18")


@pytest.mark.parametrize("name", ["README.md", "docs/errata.md", "docs/conventions.md"])
def test_user_documents_exist(name):
    assert (ROOT / name).is_file()
