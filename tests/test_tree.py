"""The tracked tree describes the project, not the history of its making.

Every file that git tracks (``git ls-files``) is checked; the test is skipped outside a git
checkout (an installed package, an unpacked source archive) or where git is not installed.
File names are checked for run names and text files line by line for history words. A file is
treated as binary, and its contents skipped, when its suffix is a known binary one (Parquet,
images, archives) or its first 8 kB hold a NUL byte or are not UTF-8; notebooks are text (JSON)
and are read with their outputs.

Offences (regular expressions, case-insensitive unless said otherwise):

* ``session``: ``session N``, ``sessions N-M`` (the word followed by a number), the word twice
  joined by ``by``, and the word after a determiner (``this``, ``that``, ``each``, ``every``,
  ``earlier``, ``previous``, ``same``, ``different``, a small number word, ...: ``_DETERMINERS``). A prose ``Python session`` or an identifier such as ``start_new_session`` does
  not match.
* ``issue``: ``issue N``, ``issue #N``, ``issues N and M``, ``issue N's``: an issue of this project
  named by its number.
* ``run name``: a token ``s<digits>`` between ``_``/``-``/``.`` separators in a tracked file's
  name (``fast_ld_cost_sN_zen1.txt``, N a number), and the same pattern, lowercase only, inside a
  line of text, so that a file named by the run that made it is caught where it is
  mentioned too. Uppercase identifiers such as ``_S0`` are not run names.

Allowed (the only exception): an upstream project's issue, written with the project's name
directly before the word (optionally as a possessive): ``numba issue #10821``, ``heyoka's issue
123``; in hard-wrapped text the name may end the previous line when the issue opens the next one
(after indentation and comment or quote marks). The name must be one of ``UPSTREAM``, the projects
ldpend builds on or is built and tested with; ``ldpend issue N`` is still an offence. A URL such
as ``https://github.com/numba/numba/issues/10821`` never matches the ``issue`` rule (``issues/``
is followed by a slash, not a space), so it needs no exception.

History words without a number ("as before", "no longer", "today's code") are not caught here;
they are left to review. The examples in this file's own test are written with their numbers or
words interpolated (``f"session {14}"``) so that the file passes its own check. The failure message
lists each offence as ``path:line: rule: matched text: the line``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

BINARY_SUFFIXES = {
    ".parquet", ".png", ".jpg", ".jpeg", ".gif", ".pdf", ".svgz", ".ico", ".woff", ".woff2",
    ".ttf", ".zip", ".gz", ".bz2", ".xz", ".tar", ".whl", ".npy", ".npz", ".pkl", ".so", ".o",
}

# projects whose issue trackers the tree may cite by number
UPSTREAM = (
    "numba", "llvmlite", "llvm", "heyoka", "heyoka.py", "sleef", "numpy", "scipy", "sympy",
    "pandas", "pyarrow", "dask", "matplotlib", "tqdm", "jupyter-book", "sphinx", "myst-nb",
    "nbval", "pytest", "selenium", "chromium", "pip", "setuptools", "cpython", "conda-forge",
)

_DETERMINERS = (r"(?:this|that|these|those|each|every|one|an?other|earlier|later|previous|next|last|same"
                r"|different|several|many|two|three|four|five)")

TEXT_RULES = [
    ("session", re.compile(r"\bsessions?\s+(?:\d+|by\s+session\b)", re.IGNORECASE)),
    ("session", re.compile(rf"\b{_DETERMINERS}\s+sessions?\b", re.IGNORECASE)),
    ("issue", re.compile(r"\bissues?\s+#?\d+", re.IGNORECASE)),
    ("run name", re.compile(r"[_-]s\d+[_.-]")),
]

_UPSTREAM_ISSUE = re.compile(
    r"\b(?:" + "|".join(re.escape(name) for name in UPSTREAM) + r")(?:'s)?\s+issues?\s+#?\d+",
    re.IGNORECASE,
)

_RUN_NAME_TOKEN = re.compile(r"s\d+", re.IGNORECASE)

_UPSTREAM_AT_END = re.compile(
    r"\b(?:" + "|".join(re.escape(name) for name in UPSTREAM) + r")(?:'s)?\s*$", re.IGNORECASE
)

# what may stand before the wrapped part of a sentence: indentation, comment and quote marks
_LINE_LEAD = re.compile(r"[\s#>*/\"'-]*")


def _allowed(rule: str, line: str, match: re.Match, previous: str) -> bool:
    """Whether ``match`` of ``rule`` is an upstream project's issue (the one exception).

    The project's name stands right before the word in the same line, or ends the previous line
    when the match opens this one (a hard-wrapped sentence: "... (numba" / "issue #N)")."""
    if rule != "issue":
        return False
    if any(up.start() <= match.start() < up.end() for up in _UPSTREAM_ISSUE.finditer(line)):
        return True
    opens_line = match.start() == _LINE_LEAD.match(line).end()
    return opens_line and _UPSTREAM_AT_END.search(previous) is not None


def line_offences(line: str, previous: str = "") -> list[tuple[str, str]]:
    """(rule, matched text) for each offence in one line of text; ``previous`` is the line before."""
    found = []
    for rule, pattern in TEXT_RULES:
        for match in pattern.finditer(line):
            if not _allowed(rule, line, match, previous):
                found.append((rule, match.group(0)))
    return found


def name_offences(path: str) -> list[str]:
    """The run-name tokens (``s26``) in a file's name, between ``_``, ``-`` or ``.``."""
    tokens = re.split(r"[_.\-]", Path(path).name)
    return [t for t in tokens if _RUN_NAME_TOKEN.fullmatch(t)]


def _tracked_files() -> list[str]:
    if shutil.which("git") is None:
        pytest.skip("git is not installed: cannot list the tracked files")
    proc = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True)
    if proc.returncode != 0 or not (ROOT / ".git").exists():
        pytest.skip(f"{ROOT} is not a git checkout: no tracked files to check")
    return [p for p in proc.stdout.decode("utf-8", "surrogateescape").split("\0") if p]


def _text(path: Path) -> str | None:
    """The file's text, or None for a binary (or missing) file."""
    if path.suffix.lower() in BINARY_SUFFIXES or not path.is_file():
        return None
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def test_rules_catch_history_and_allow_upstream():
    # numbers interpolated, so that this file's own text holds no offence
    assert line_offences(f"the cost in session {14} was") == [("session", f"session {14}")]
    assert line_offences(f"until sessions {16}-27") == [("session", f"sessions {16}")]
    word = "session"  # kept out of the literals, so that this file passes its own check
    assert line_offences(f"measured {word} by {word}")
    assert line_offences(f"that {word}'s three runs")
    assert line_offences(f"in different {word}s")
    assert line_offences(f"what issue {3}'s targets are")
    assert line_offences(f"issues {3} and 4")
    assert line_offences(f"see issue #{12}")
    assert line_offences(f"ldpend issue {3}")
    assert line_offences(f"results/reruns/fast_ld_cost_s{26}_zen1.txt")
    assert line_offences(f"numba's own key leaves out (numba issue #{10821})") == []
    assert line_offences(f"a heyoka issue {123} workaround") == []
    assert line_offences(f"issue #{1833}).  Here", previous="the user guide; numba") == []
    assert line_offences(f"# issue #{1833}", previous="# as numba") == []
    assert line_offences(f"issue #{1833}", previous="numba's guide, then")
    assert line_offences(f"see issue #{1833}", previous="numba")
    assert line_offences(f"https://github.com/numba/numba/issues/{10821}") == []
    assert line_offences("start a short Python session: import ldpend") == []
    assert line_offences("proc = Popen(cmd, start_new_session=True)") == []
    assert line_offences("_S1 = -2.50507477628578072866e-8; S/S13") == []
    assert line_offences("an issue with large momenta") == []
    assert name_offences(f"benchmarks/results/reruns/fast_ld_cost_s{26}_zen1.txt") == [f"s{26}"]
    assert name_offences("data/x/points/alpha_1.0/sigma_0.0625/energy_-0.078125.parquet") == []
    assert name_offences("benchmarks/results/sensitivity.txt") == []


def test_tracked_files_name_no_sessions_issues_or_runs():
    offences = []
    for rel in _tracked_files():
        for token in name_offences(rel):
            offences.append(f"{rel}: run name in file name: {token}")
        text = _text(ROOT / rel)
        if text is None:
            continue
        lines = text.splitlines()
        for number, line in enumerate(lines, start=1):
            previous = lines[number - 2] if number > 1 else ""
            for rule, matched in line_offences(line, previous):
                excerpt = line.strip()
                if len(excerpt) > 120:
                    at = max(0, excerpt.find(matched) - 40)
                    excerpt = ("..." if at else "") + excerpt[at:at + 120] + "..."
                offences.append(f"{rel}:{number}: {rule}: {matched!r}: {excerpt}")
    assert not offences, (
        f"{len(offences)} history words in tracked files (git log keeps history; "
        "see tests/test_tree.py's docstring for the rules):\n" + "\n".join(offences)
    )
