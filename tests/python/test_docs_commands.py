"""The commands the docs tell a reader to type, checked as written.

Every fenced block whose info string is sh, bash, shell or console, in README.md, docs/*.md,
udev/README.md, tests/vcan/README.md, fuzz/README.md and tools/tether-monitor/README.md,
is one test case (id `FILE:LINE`, the line of the opening fence). The line right before the
fence says what to do with it:

    <!-- doc-test: run -->          run as written, one `bash -euo pipefail` script from the
                                    repository root; must exit 0. Cheap commands only
                                    (seconds, no root, no network, no CAN hardware); what it
                                    writes must be git-ignored (out/ is).
    <!-- doc-test: parse -->        not run: `bash -n`; every repository path it names exists
                                    (executable when invoked directly); every `tether` /
                                    `tether-sim` invocation (bare, target/release/..., or
                                    `cargo run -p PKG [--bin B] -- ARGS`) is accepted by the
                                    binary's argument parser (TETHER_CHECK_ARGS=1: it parses,
                                    prints `arguments accepted` and exits 0, or exits 2 with
                                    clap's usage error; nothing opened); `tether-monitor`'s by
                                    its argparse parser; `cargo build/test/bench/run -p PKG`
                                    names workspace packages (and targets) cargo metadata
                                    knows; `cargo fuzz run|tmin|build T` names a fuzz target.
                                    Commands under sudo and system tools (ip, modprobe,
                                    udevadm, candump, ...) get `bash -n` and the path check.
    <!-- doc-test: vcan -->         needs vcan0/vcan1: checked like `parse`.
    <!-- doc-test: skip: REASON --> not checked; the reason is required.

An unmarked block or an unknown mode fails. In every mode but skip, a doc that runs a bare
`tether`, `tether-sim` must put target/release on PATH
(`export PATH="$PWD/target/release:$PATH"`) in a shell block before the first use, and one
that runs a bare `tether-monitor`, `pytest` or `python -m cantools|can...|canopen` must
activate the venv (`. .venv/bin/activate`) first: the test's own PATH has both, but only
because the docs tell the reader to.

Binaries: $TETHER_BIN_DIR, else target/release. The `run` blocks get PATH = the bin dir,
the venv's bin (this interpreter's when it runs from a venv, else .venv/bin), then the
caller's PATH. A `run` block runs after the doc's earlier `run` blocks (run once each per
session, in doc order), as a reader going down the page would. When a binary is missing the
case is skipped saying what to build, or fails when TETHER_DOCS_REQUIRE_BINS=1.

Also here: no tracked file points at the shared workspace outside the repository, and
every citation of the design document names `docs/design.md`, which exists.
"""

import contextlib
import fnmatch
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from functools import lru_cache
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")),
        "udev/README.md", "tests/vcan/README.md", "fuzz/README.md",
        "tools/tether-monitor/README.md"]
SHELL_INFO = {"sh", "bash", "shell", "console"}
MARKER = re.compile(r"^\s*<!--\s*doc-test:\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})\s*([^`\s]*)")
MODES = ("run", "parse", "vcan", "skip")
BIN_DIR = Path(os.environ.get("TETHER_BIN_DIR") or ROOT / "target" / "release")
REQUIRE_BINS = os.environ.get("TETHER_DOCS_REQUIRE_BINS") == "1"
BUILD_HINT = ("build them: cargo build --release -p tether-cli -p tether-firmware-sim "
              "(or point TETHER_BIN_DIR at a folder that has them)")
HOOKED = ("tether", "tether-sim")           # binaries with the TETHER_CHECK_ARGS hook
OUR_BINS = ("tether", "tether-sim")
VENV_MODULES = ("cantools", "can", "canopen", "pytest", "tether_monitor", "matplotlib")
# System tools: `bash -n` and the path check only (they need root, hardware or a network).
SYSTEM = {"ip", "modprobe", "udevadm", "systemctl", "networkctl", "ethtool", "candump",
          "cansend", "canbusload", "canplayer", "apt-get", "apt", "kill", "cat", "grep",
          "export", ".", "source", "echo", "sleep", "wait", "head", "tail", "sed", "test",
          "[", "true", "false", "ls", "cp", "mv", "mkdir", "touch", "rm", "tee", "cd",
          "printf", "diff", "cmp"}
KEYWORDS = {"do", "then", "else", "elif", "if", "while", "until", "!", "{", "}", "done",
            "fi", "esac", "time"}
OUTPUT_OPTS = {"--out", "--out-dir", "-o", "--output", "--plot", "--json", "--prefix",
               "--target-dir"}
RUN_TIMEOUT_S = 60
VENV_LINE = re.compile(r"(^|[\s;&|])(\.|source)\s+\S*\.venv/bin/activate\b|PATH=\S*\.venv/bin")
BIN_PATH_LINE = re.compile(r"PATH=\S*target/release")


# --- the docs' blocks -----------------------------------------------------------------------

class Block:
    def __init__(self, doc, line, info, body_lines, marker, marker_error):
        self.doc, self.line, self.info = doc, line, info
        self.body_lines = body_lines            # [(file line number, text)]
        self.marker, self.marker_error = marker, marker_error

    @property
    def id(self):
        return f"{self.doc}:{self.line}"

    @property
    def mode(self):
        return self.marker.split(":", 1)[0].strip() if self.marker else None

    def script_lines(self):
        """(line number, command text): a console block's `$ ` lines, else every line."""
        if self.info == "console":
            return [(n, t.split("$ ", 1)[1]) for n, t in self.body_lines
                    if t.lstrip().startswith("$ ")]
        return list(self.body_lines)

    def script(self):
        return "\n".join(t for _, t in self.script_lines()) + "\n"


def parse_doc(doc):
    """(shell blocks, stray marker errors) of one markdown file."""
    lines = (ROOT / doc).read_text(encoding="utf-8").splitlines()
    blocks, errors, i = [], [], 0
    used_markers, in_blocks = set(), set()
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, info = m.group(1), m.group(2), m.group(3).lower()
        start = i
        body = []
        i += 1
        while i < len(lines):
            s = lines[i]
            if s.strip().startswith(fence[0] * len(fence)) and \
                    s.strip().strip(fence[0]) == "" and len(s.strip()) >= len(fence):
                break
            body.append((i + 1, s[len(indent):] if s.startswith(indent) else s.lstrip()))
            in_blocks.add(i)
            i += 1
        i += 1
        marker = marker_error = None
        prev = lines[start - 1] if start > 0 else ""
        pm = MARKER.match(prev)
        if pm:
            used_markers.add(start - 1)
            marker = pm.group(1)
        if info not in SHELL_INFO:
            if pm:
                errors.append(f"{doc}:{start}: a doc-test marker before a `{info or 'plain'}` "
                              "block (only sh/bash/shell/console blocks are checked)")
            continue
        if not pm:
            marker_error = (f"{doc}:{start + 1}: `{info}` block without a "
                            "`<!-- doc-test: run|parse|vcan|skip: REASON -->` line right before it")
        else:
            mode = marker.split(":", 1)[0].strip()
            if mode not in MODES:
                marker_error = f"{doc}:{start + 1}: unknown doc-test mode `{marker}`"
            elif mode == "skip" and not marker.partition(":")[2].strip():
                marker_error = f"{doc}:{start + 1}: `skip` needs a reason (`skip: REASON`)"
            elif mode != "skip" and marker != mode:
                marker_error = f"{doc}:{start + 1}: `{marker}`: only skip takes a reason"
        blocks.append(Block(doc, start + 1, info, body, marker, marker_error))
    for n, s in enumerate(lines):
        if MARKER.match(s) and n not in used_markers and n not in in_blocks:
            errors.append(f"{doc}:{n + 1}: doc-test marker not right before a fenced block")
    return blocks, errors


@lru_cache(maxsize=None)
def doc_blocks(doc):
    if not (ROOT / doc).is_file():
        return (), (f"{doc}: missing",)
    blocks, errors = parse_doc(doc)
    return tuple(blocks), tuple(errors)


def all_blocks():
    return [b for doc in DOCS for b in doc_blocks(doc)[0]]


# --- a small shell reader --------------------------------------------------------------------

OPS = ("&&", "||", ";;", ">>", "&>", ">&", "|", ";", "&", "(", ")", ">", "<")
SUBST = "\x00S"


def logical_lines(lines):
    """Join backslash continuations: [(first line number, text)]."""
    out, buf, first = [], "", None
    for n, t in lines:
        if first is None:
            first = n
        if t.endswith("\\") and not t.endswith("\\\\"):
            buf += t[:-1] + " "
            continue
        out.append((first, buf + t))
        buf, first = "", None
    if buf:
        out.append((first, buf))
    return out


def _closing_paren(s, i):
    """Index of the `)` closing the `$(` whose `(` is at s[i-1]."""
    depth, q = 1, None
    while i < len(s):
        c = s[i]
        if q == "'":
            q = None if c == "'" else q
        elif q == '"':
            if c == "\\":
                i += 1
            elif c == '"':
                q = None
        elif c in "'\"":
            q = c
        elif c == "\\":
            i += 1
        elif c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
            if depth == 0:
                return i
        i += 1
    raise ValueError("unclosed $(")


def tokenize(s):
    """Words and operators of one logical line: ([('w', text) | ('op', text)], [substitutions]).
    Quotes are removed; `$(...)` becomes a placeholder, its text returned for checking;
    `$VAR` stays literal; comments are dropped."""
    toks, subs = [], []
    word, in_word, i = "", False, 0

    def end():
        nonlocal word, in_word
        if in_word:
            toks.append(("w", word))
        word, in_word = "", False

    while i < len(s):
        c = s[i]
        if c in " \t":
            end()
        elif c == "#" and not in_word:
            break
        elif c == "'":
            j = s.index("'", i + 1)
            word += s[i + 1:j]
            in_word, i = True, j
        elif c == '"':
            i += 1
            while s[i] != '"':
                if s[i] == "\\" and s[i + 1] in '"\\$`':
                    word += s[i + 1]
                    i += 2
                elif s.startswith("$(", i):
                    j = _closing_paren(s, i + 2)
                    subs.append(s[i + 2:j])
                    word += SUBST
                    i = j + 1
                else:
                    word += s[i]
                    i += 1
            in_word = True
        elif c == "\\":
            word += s[i + 1] if i + 1 < len(s) else ""
            in_word, i = True, i + 1
        elif s.startswith("$(", i):
            j = _closing_paren(s, i + 2)
            subs.append(s[i + 2:j])
            word += SUBST
            in_word, i = True, j
        else:
            op = next((o for o in OPS if s.startswith(o, i)), None)
            if op is None:
                word += c
                in_word = True
            else:
                if op in (">", ">>", "<", ">&") and in_word and word.isdigit():
                    word, in_word = "", False           # 2>file: a file descriptor
                end()
                toks.append(("op", op))
                i += len(op) - 1
        i += 1
    end()
    return toks, subs


class Command:
    """One simple command: argv after assignments and wrappers, what it redirects."""

    def __init__(self, line, argv, assigns, outputs, inputs, privileged, wrappers):
        self.line, self.argv, self.assigns = line, argv, assigns
        self.outputs, self.inputs = outputs, inputs
        self.privileged, self.wrappers = privileged, wrappers


def commands_of(lines):
    """Simple commands of a script (list of (line, text)), substitutions included."""
    out = []

    def split(line, text):
        toks, subs = tokenize(text)
        for sub in subs:
            split(line, sub)
        cur = []
        for kind, t in toks + [("op", ";")]:
            if kind == "op" and t not in (">", ">>", "<", ">&", "&>"):
                if cur:
                    out.append(simple(line, cur))
                cur = []
            else:
                cur.append((kind, t))

    def simple(line, toks):
        argv, outputs, inputs, assigns = [], [], [], []
        it = iter(toks)
        for kind, t in it:
            if kind == "op":
                nxt = next(it, ("w", ""))[1]
                (inputs if t == "<" else outputs).append(nxt)
            else:
                argv.append(t)
        while argv and argv[0] in KEYWORDS:
            argv.pop(0)
        if argv and argv[0] in ("for", "case", "select"):
            argv = []
        while argv and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", argv[0]):
            assigns.append(argv.pop(0))
        privileged, wrappers = False, []
        while argv:
            if argv[0] == "sudo":
                privileged = True
                wrappers.append(argv.pop(0))
                while argv and argv[0].startswith("-"):
                    opt = argv.pop(0)
                    if opt in ("-u", "-g") and argv:
                        argv.pop(0)
            elif argv[0] in ("env", "exec", "nohup", "command"):
                wrappers.append(argv.pop(0))
                while argv and (argv[0].startswith("-") or "=" in argv[0]):
                    assigns.append(argv.pop(0))
            elif argv[0] == "timeout" and len(argv) > 1:
                wrappers.append(argv.pop(0))
                argv.pop(0)
            elif norm(argv[0]) == "tests/vcan/run.sh" and len(argv) > 1:
                wrappers.append(argv.pop(0))
            else:
                break
        return Command(line, argv, assigns, outputs, inputs, privileged, wrappers)

    for line, text in logical_lines(lines):
        split(line, text)
    return [c for c in out if c.argv or c.outputs or c.wrappers]


def norm(word, cwd="."):
    """A relative path word as a repository path (posix, no ./), or None."""
    if not word or word.startswith("-") or any(x in word for x in "$*?…<>{}~\x00") \
            or "://" in word or "#" in word:
        return None
    if word.startswith("/"):
        return None
    p = os.path.normpath(os.path.join(cwd, word))
    return None if p.startswith("..") else PurePosixPath(p).as_posix()


# --- repository facts -------------------------------------------------------------------------

@lru_cache(maxsize=None)
def tracked():
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    files = [f for f in out.stdout.decode().split("\0") if f]
    dirs = {str(PurePosixPath(f).parents[i]) for f in files
            for i in range(len(PurePosixPath(f).parents) - 1)}
    return frozenset(files), frozenset(dirs)


@lru_cache(maxsize=None)
def ignored(path):
    for p in (path, path.rstrip("/") + "/x"):
        r = subprocess.run(["git", "check-ignore", "-q", p], cwd=ROOT, check=False)
        if r.returncode == 0:
            return True
    return False


def in_repo_tree(rel, cwd="."):
    """Whether `rel` (a repository path reached from folder `cwd`) starts with a tracked
    file or folder past what it shares with cwd: then it names something of the
    repository's and must exist (out/..., target/..., .venv/... need not)."""
    files, dirs = tracked()
    parts, base = PurePosixPath(rel).parts, PurePosixPath(cwd).parts if cwd != "." else ()
    common = 0
    while common < min(len(parts), len(base)) and parts[common] == base[common]:
        common += 1
    head = "/".join(parts[:common + 1])
    return head in files or head in dirs


def exists_in_repo(rel):
    files, dirs = tracked()
    if rel in files or rel in dirs:
        return True
    return (ROOT / rel).exists() and not ignored(rel)


def executable(rel):
    files, _ = tracked()
    if rel in files:
        r = subprocess.run(["git", "ls-files", "-s", "--", rel], cwd=ROOT, capture_output=True,
                           text=True, check=True)
        if not r.stdout.startswith("100755"):
            return False
    return os.access(ROOT / rel, os.X_OK)


@lru_cache(maxsize=None)
def cargo_metadata():
    r = subprocess.run(["cargo", "metadata", "--no-deps", "--format-version", "1"], cwd=ROOT,
                       capture_output=True, text=True, check=False, timeout=120)
    if r.returncode != 0:
        raise RuntimeError(f"cargo metadata failed: {r.stderr[-2000:]}")
    return {p["name"]: p for p in json.loads(r.stdout)["packages"]}


def fuzz_targets(project):
    text = (ROOT / project / "Cargo.toml").read_text()
    try:
        import tomllib
        return {b["name"] for b in tomllib.loads(text).get("bin", [])}
    except ImportError:                      # Python < 3.11
        return set(re.findall(r'\[\[bin\]\]\s*name\s*=\s*"([^"]+)"', text))


def venv_bin():
    if sys.prefix != getattr(sys, "base_prefix", sys.prefix):
        return Path(sys.executable).parent
    v = ROOT / ".venv" / "bin"
    return v if (v / "python").exists() else None


def bin_path(name):
    return BIN_DIR / name


def missing(what):
    """Skip (or fail with TETHER_DOCS_REQUIRE_BINS=1) for a missing tool."""
    if REQUIRE_BINS:
        pytest.fail(what)
    pytest.skip(what)


# --- the static checks ---------------------------------------------------------------------

class Analysis:
    """What a block's commands need and what is wrong with them."""

    def __init__(self):
        self.errors = []
        self.invocations = []        # (line, binary, args, how)
        self.monitor_calls = []      # (line, args)
        self.needs_bins = set()      # bare or target/release binaries to have for `run`
        self.needs_venv = False
        self.needs_monitor = False
        self.created = []            # repository paths the block writes


def first_line(doc, pattern):
    """File line of the first shell-block line (in any block of doc) matching pattern."""
    for b in doc_blocks(doc)[0]:
        for n, t in b.body_lines:
            if pattern.search(t):
                return n
    return None


def which_binary(argv0, cwd):
    """`tether`, `tether-sim`, ... when argv0 runs one of our binaries, and how."""
    if argv0 in OUR_BINS:
        return argv0, "bare"
    w = argv0.replace("$PWD/", "").replace("${PWD}/", "")
    p = norm(w, cwd)
    if p and PurePosixPath(p).parent.as_posix() in ("target/release", "target/debug") \
            and PurePosixPath(p).name in OUR_BINS:
        return PurePosixPath(p).name, "path"
    return None, None


def analyse(block, created_before):
    """Static checks of one block (created_before: paths earlier blocks of the doc write)."""
    a = Analysis()
    created = set(created_before)
    doc = block.doc
    try:
        cmds = commands_of(block.script_lines())
    except (ValueError, IndexError) as e:
        a.errors.append(f"{block.id}: cannot read the block's quoting: {e}")
        return a
    cwd = "."
    path_line = first_line(doc, BIN_PATH_LINE)
    venv_line = first_line(doc, VENV_LINE)

    def need_path_line(line, name):
        if path_line is None or path_line > line:
            a.errors.append(f"{doc}:{line}: bare `{name}` before the doc puts it on PATH: add "
                            '`export PATH="$PWD/target/release:$PATH"` (in a shell block, '
                            "after the build) before the first use, or write target/release/"
                            f"{name}")

    def need_venv_line(line, what):
        if venv_line is None or venv_line > line:
            a.errors.append(f"{doc}:{line}: `{what}` needs the project's venv, but the doc "
                            "activates none before: add `. .venv/bin/activate` (after "
                            "tests/python/setup-venv.sh) before it, or write .venv/bin/...")

    def check_path(line, word, invoked=False, output=False):
        if re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", word):
            word = word.split("=", 1)[1]                  # export VAR=PATH
        word = re.sub(r"^\$\{?PWD\}?/", "", word)
        rel = norm(word, cwd)
        if rel is None:
            return
        if output:
            created.add(rel)
            a.created.append((line, rel))
            return
        if rel in created or any(rel.startswith(c + "/") for c in created):
            return
        if not in_repo_tree(rel, cwd):
            return
        if not exists_in_repo(rel):
            a.errors.append(f"{doc}:{line}: `{word}`: no such file or folder in the repository")
        elif invoked and not executable(rel):
            a.errors.append(f"{doc}:{line}: `{word}` is run directly but is not executable "
                            "(git mode 100755)")

    for c in cmds:
        line = c.line
        for w in c.wrappers:
            if norm(w) == "tests/vcan/run.sh":
                check_path(line, w, invoked=True)
        for o in c.outputs:
            check_path(line, o, output=True)
        for i in c.inputs:
            check_path(line, i)
        for asg in c.assigns:
            check_path(line, asg.split("=", 1)[1])
        if not c.argv:
            continue
        argv = c.argv
        cmd = argv[0]
        # What it writes.
        if cmd in ("cp", "mv") and len(argv) >= 3:
            check_path(line, argv[-1], output=True)
            argv_in = argv[1:-1]
        elif cmd in ("mkdir", "touch", "tee"):
            for w in argv[1:]:
                check_path(line, w, output=True)
            argv_in = []
        else:
            argv_in = argv[1:]
        skip_next = False
        for k, w in enumerate(argv_in):
            if skip_next:
                skip_next = False
                continue
            if w in OUTPUT_OPTS and k + 1 < len(argv_in) and not argv_in[k + 1].startswith("-"):
                check_path(line, argv_in[k + 1], output=True)
                skip_next = True
                continue
            if w.startswith("--") and "=" in w and w.split("=", 1)[0] in OUTPUT_OPTS:
                check_path(line, w.split("=", 1)[1], output=True)
                continue
            if w.startswith("--") and "=" in w:
                w = w.split("=", 1)[1]
            if "/" in w:
                check_path(line, w)
        # The command itself.
        if cmd == "cd":
            target = argv[1] if len(argv) > 1 else "."
            rel = norm(target, cwd)
            if rel is None:
                a.errors.append(f"{doc}:{line}: `cd {target}`: cannot follow")
            else:
                check_path(line, target)
                cwd = rel
            continue
        if "/" in cmd or cmd.startswith("."):
            check_path(line, cmd, invoked=cmd not in (".",))
        if cmd in (".", "source") and len(argv) > 1:
            continue
        if c.privileged or cmd in SYSTEM:
            continue
        binary, how = which_binary(cmd, cwd)
        if binary:
            if how == "bare":
                need_path_line(line, binary)
            a.needs_bins.add((binary, how))
            a.invocations.append((line, binary, argv[1:], f"`{' '.join(argv)}`"))
            continue
        if PurePosixPath(cmd).name == "tether-monitor":
            if cmd == "tether-monitor":
                need_venv_line(line, "tether-monitor")
            a.needs_monitor = True
            a.monitor_calls.append((line, argv[1:]))
            continue
        if cmd == "pytest":
            need_venv_line(line, "pytest")
            a.needs_venv = True
            continue
        if re.fullmatch(r"python3?(\.\d+)?|\S*/python3?(\.\d+)?|\$\{?\w+\}?", cmd):
            if "-m" in argv:
                mod = argv[argv.index("-m") + 1] if argv.index("-m") + 1 < len(argv) else ""
                top = mod.split(".")[0]
                if top in VENV_MODULES:
                    if re.fullmatch(r"python3?(\.\d+)?", cmd):
                        need_venv_line(line, f"{cmd} -m {mod}")
                    if not cmd.startswith("$"):
                        a.needs_venv = True
                    if top == "tether_monitor":
                        a.needs_monitor = True
            else:
                script = next((w for w in argv[1:] if not w.startswith("-")), None)
                if script and script.endswith(".py") and "/" not in script:
                    check_path(line, "./" + script)
            continue
        if cmd == "cargo":
            check_cargo(a, doc, line, argv[1:], cwd)
            continue
    return a


def check_cargo(a, doc, line, args, cwd):
    where = f"{doc}:{line}"
    toolchain = None
    if args and args[0].startswith("+"):
        toolchain = args.pop(0)
    if not args:
        return
    sub, rest = args[0], args[1:]
    if sub == "fuzz":
        project = cwd if (ROOT / cwd / "fuzz_targets").is_dir() else \
            PurePosixPath(cwd, "fuzz").as_posix()
        if not (ROOT / project / "Cargo.toml").is_file():
            a.errors.append(f"{where}: `cargo fuzz` outside a cargo-fuzz project")
            return
        if toolchain != "+nightly":
            a.errors.append(f"{where}: cargo fuzz needs the nightly toolchain "
                            "(`cargo +nightly fuzz`)")
        if rest and rest[0] in ("run", "tmin", "build", "cmin", "coverage"):
            takes_value = {"-s", "--sanitizer", "--target-dir", "--features", "-j", "--jobs",
                           "--target", "--build-std"}
            pos, skip = [], False
            for w in rest[1:]:
                if w == "--":
                    break
                if skip:
                    skip = False
                elif w in takes_value:
                    skip = True
                elif not w.startswith("-"):
                    pos.append(w)
            if pos and norm(pos[0]) is not None and pos[0] not in fuzz_targets(project):
                a.errors.append(f"{where}: `{pos[0]}` is not a fuzz target of {project}/Cargo.toml")
            elif not pos and rest[0] != "build":
                a.errors.append(f"{where}: `cargo fuzz {rest[0]}` without a target")
        return
    if sub not in ("build", "test", "bench", "run", "check", "clippy", "doc"):
        return
    try:
        meta = cargo_metadata()
    except RuntimeError as e:
        a.errors.append(f"{where}: {e}")
        return
    if cwd != ".":
        a.errors.append(f"{where}: cargo {sub} from {cwd}/, not the workspace root")
        return
    pkgs, targets, after = [], [], None
    k = 0
    while k < len(rest):
        w = rest[k]
        if w == "--":
            after = rest[k + 1:]
            break
        val = rest[k + 1] if k + 1 < len(rest) else None
        if w in ("-p", "--package"):
            pkgs.append(val)
            k += 2
            continue
        if w.startswith("-p") and len(w) > 2 and not w.startswith("--"):
            pkgs.append(w[2:])
        elif w.startswith("--package="):
            pkgs.append(w.split("=", 1)[1])
        elif w in ("--bin", "--test", "--bench", "--example") and val and not val.startswith("-"):
            targets.append((w[2:], val))
            k += 2
            continue
        elif w in ("--features", "--target-dir", "--profile", "--manifest-path", "-j", "--jobs",
                   "--target", "-F"):
            k += 2
            continue
        k += 1
    for p in pkgs:
        if p not in meta:
            a.errors.append(f"{where}: `-p {p}`: no such workspace package "
                            f"(cargo metadata knows {', '.join(sorted(meta))})")
    known = [meta[p] for p in pkgs if p in meta]
    if not pkgs:
        if sub == "run":
            a.errors.append(f"{where}: `cargo run` without -p in a virtual workspace")
        return
    for kind, name in targets:
        names = [t["name"] for p in known for t in p["targets"] if kind in t["kind"]]
        if not any(fnmatch.fnmatchcase(n, name) for n in names):
            a.errors.append(f"{where}: `--{kind} {name}`: no such {kind} target in "
                            f"{', '.join(pkgs)} (has {', '.join(names) or 'none'})")
    if sub != "run" or not known:
        return
    pkg = known[0]
    bins = [t["name"] for t in pkg["targets"] if "bin" in t["kind"]]
    chosen = next((n for k2, n in targets if k2 == "bin"), None)
    if chosen is None:
        if pkg.get("default_run"):
            chosen = pkg["default_run"]
        elif len(bins) == 1:
            chosen = bins[0]
        else:
            a.errors.append(
                f"{where}: `cargo run -p {pkg['name']}` cannot pick a binary: the package has "
                f"{len(bins)} ({', '.join(bins)}) and no `default-run` (cargo exits 101, "
                f"\"could not determine which binary to run\"); write `--bin NAME`")
            return
    if chosen in OUR_BINS:
        a.invocations.append((line, chosen, list(after or []),
                              f"`cargo {' '.join(args)}`"))


@lru_cache(maxsize=None)
def doc_analyses(doc):
    """Each block's Analysis, in order, with what earlier blocks created carried over."""
    created, out = [], {}
    for b in doc_blocks(doc)[0]:
        if b.mode == "skip" or b.marker_error:
            continue
        a = analyse(b, created)
        created += [p for _, p in a.created]
        out[b.line] = a
    return out


# --- checks that need the binaries -------------------------------------------------------------

@lru_cache(maxsize=None)
def hook_status(binary):
    """None when the TETHER_CHECK_ARGS hook works in BIN_DIR/binary, else why not. The
    probe names a file that does not exist, so a binary without the hook fails on it
    instead of opening anything."""
    probe = {"tether": ["bus-load", "--config", "/nonexistent/tether-docs-probe.toml"],
             "tether-sim": ["--rig-file", "/nonexistent/tether-docs-probe.toml"]}[binary]
    r = subprocess.run([bin_path(binary), *probe], cwd=ROOT, capture_output=True, text=True,
                       env=dict(os.environ, TETHER_CHECK_ARGS="1"), timeout=30, check=False)
    if r.returncode == 0 and "arguments accepted" in r.stdout:
        return None
    return (f"{bin_path(binary)} has no TETHER_CHECK_ARGS hook (probe `{binary} "
            f"{' '.join(probe)}` with TETHER_CHECK_ARGS=1 exited {r.returncode}: "
            f"{(r.stderr or r.stdout).strip()[:300]}); its arguments are not checked, and "
            "the commands are not run for real")


def check_invocations(block, a, errors):
    needed = sorted({b for _, b, _, _ in a.invocations if b in HOOKED})
    absent = [b for b in needed if not os.access(bin_path(b), os.X_OK)]
    if absent:
        if errors:
            errors.append(f"(and {', '.join(absent)} missing from {BIN_DIR}: {BUILD_HINT})")
            return
        missing(f"{', '.join(absent)} not in {BIN_DIR}: {BUILD_HINT}")
    for line, binary, args, shown in a.invocations:
        if binary not in HOOKED:
            continue                       # a binary without the hook
        why = hook_status(binary)
        if why:
            errors.append(f"{block.doc}:{line}: {shown}: not checked: {why}")
            continue
        bad = [w for w in args if any(x in w for x in ("$", SUBST, "…"))]
        if bad:
            errors.append(f"{block.doc}:{line}: {shown}: cannot check arguments {bad} "
                          "(variables, substitutions, placeholders)")
            continue
        r = subprocess.run([bin_path(binary), *args], cwd=ROOT, capture_output=True,
                           text=True, env=dict(os.environ, TETHER_CHECK_ARGS="1"),
                           timeout=30, check=False)
        info = any(w in ("--help", "-h", "--version", "-V") for w in args)
        if r.returncode != 0 or not (info or "arguments accepted" in r.stdout):
            errors.append(f"{block.doc}:{line}: {shown}: {binary} refuses the arguments "
                          f"(exit {r.returncode}):\n{(r.stderr or r.stdout).strip()}")


def check_monitor_calls(block, a, errors):
    if not a.monitor_calls:
        return
    sys.path.insert(0, str(ROOT / "tools" / "tether-monitor"))
    try:
        from tether_monitor.cli import parser
    except ImportError as e:
        missing(f"tether_monitor's parser cannot be imported here ({e}): run the test with "
                "the venv's python (tests/python/setup-venv.sh prints it)")
    finally:
        sys.path.pop(0)
    for line, args in a.monitor_calls:
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                parser().parse_args(args)
        except SystemExit as e:
            if e.code:
                errors.append(f"{block.doc}:{line}: `tether-monitor {' '.join(args)}`: "
                              f"refused:\n{err.getvalue().strip()}")


# --- running ---------------------------------------------------------------------------------

RUN_RESULTS = {}       # block id -> None (passed) or the failure text


def run_env():
    env = dict(os.environ)
    env.pop("TETHER_CHECK_ARGS", None)
    path = [str(BIN_DIR)]
    vb = venv_bin()
    if vb:
        path.append(str(vb))
    env["PATH"] = os.pathsep.join(path + [env.get("PATH", "")])
    return env


def untracked_new(since):
    r = subprocess.run(["git", "ls-files", "--others", "--exclude-standard", "-z"], cwd=ROOT,
                       capture_output=True, check=True)
    out = []
    for f in r.stdout.decode().split("\0"):
        if f:
            try:
                if (ROOT / f).stat().st_mtime >= since - 1:
                    out.append(f)
            except FileNotFoundError:
                pass
    return set(out)


def run_prerequisites(block, a):
    """Skip or fail when what the block runs is not there."""
    need = []
    for binary, how in sorted(a.needs_bins):
        exe = bin_path(binary) if how == "bare" else ROOT / "target" / "release" / binary
        if not os.access(exe, os.X_OK):
            need.append(f"{exe} missing: {BUILD_HINT}")
    vb = venv_bin()
    if (a.needs_venv or a.needs_monitor or ".venv/" in block.script()) and not vb:
        need.append("no venv: create it with tests/python/setup-venv.sh and run the test with "
                    "its python")
    if ".venv/" in block.script() and not (ROOT / ".venv" / "bin" / "activate").exists():
        need.append(f"{ROOT / '.venv'} missing: tests/python/setup-venv.sh creates it")
    if a.needs_monitor and not shutil.which("tether-monitor", path=run_env()["PATH"]):
        need.append("tether-monitor is not installed in the venv: "
                    ".venv/bin/python -m pip install ./tools/tether-monitor")
    if need:
        missing("; ".join(need))


def run_block(block):
    """Run it once per session; returns None or the failure text."""
    if block.id in RUN_RESULTS:
        return RUN_RESULTS[block.id]
    a = doc_analyses(block.doc)[block.line]
    errors = list(a.errors)
    for line, rel in a.created:
        if not ignored(rel):
            errors.append(f"{block.doc}:{line}: a `run` block writes `{rel}`, which git does "
                          "not ignore (write under out/)")
    if errors:
        RUN_RESULTS[block.id] = "\n".join(errors)
        return RUN_RESULTS[block.id]
    for earlier in doc_blocks(block.doc)[0]:
        if earlier.line >= block.line:
            break
        if earlier.mode == "run" and not earlier.marker_error:
            why = run_block(earlier)
            if why:
                return f"an earlier run block of the doc, {earlier.id}, failed:\n{why}"
    run_prerequisites(block, a)
    start = time.time()
    before = untracked_new(start)
    # A session of its own, so that a timeout also ends what the block started in the
    # background.
    proc = subprocess.Popen(["bash", "-euo", "pipefail", "-c", block.script()], cwd=ROOT,
                            env=run_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
        rc = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        rc = f"killed at the {RUN_TIMEOUT_S} s time-out"
    took = time.time() - start
    how = rc if isinstance(rc, str) else f"exited {rc}"
    print(f"{block.id}: ran in {took:.1f} s, {how}")
    result = None
    if rc != 0:
        result = (f"{block.id}: the block {how} after {took:.1f} s\n--- script\n"
                  f"{block.script()}--- stdout (tail)\n{out[-4000:]}\n--- stderr (tail)\n"
                  f"{err[-4000:]}")
    else:
        strays = sorted(untracked_new(start) - before)
        if strays:
            result = (f"{block.id}: the block left files git does not ignore: "
                      f"{', '.join(strays[:10])} (write under out/)")
    RUN_RESULTS[block.id] = result
    return result


# --- the tests -----------------------------------------------------------------------------------

BLOCKS = all_blocks()


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_doc_block(block):
    if block.marker_error:
        pytest.fail(block.marker_error)
    if block.mode == "skip":
        pytest.skip(f"{block.id}: {block.marker.split(':', 1)[1].strip()}")
    r = subprocess.run(["bash", "-n"], input=block.script(), capture_output=True, text=True,
                       check=False)
    if r.returncode != 0:
        pytest.fail(f"{block.id}: bash -n:\n{r.stderr}")
    if block.mode == "run":
        why = run_block(block)
        if why:
            pytest.fail(why)
        return
    a = doc_analyses(block.doc)[block.line]
    errors = list(a.errors)
    check_monitor_calls(block, a, errors)
    check_invocations(block, a, errors)
    if errors:
        pytest.fail("\n".join(errors))


@pytest.mark.parametrize("doc", DOCS)
def test_doc_markers_stand_before_shell_blocks(doc):
    errors = doc_blocks(doc)[1]
    assert not errors, "\n".join(errors)


def tracked_texts():
    files, _ = tracked()
    for f in sorted(files):
        try:
            data = (ROOT / f).read_bytes()
        except (FileNotFoundError, IsADirectoryError):
            continue
        if b"\0" in data[:8192]:
            continue
        yield f, data.decode("utf-8", errors="replace")


def test_no_tracked_file_points_outside_the_repository():
    needles = ("../" + "shared", "/work/" + "shared")
    hits = [f"{f}:{n}: {line.strip()[:120]}" for f, text in tracked_texts()
            for n, line in enumerate(text.splitlines(), 1) if any(x in line for x in needles)]
    assert not hits, "files that name the shared workspace:\n" + "\n".join(hits)


def test_design_citations_name_docs_design_md():
    # A citation: `design` or `design.md`, any case, with whatever path precedes it, then a
    # section sign. Only `docs/design.md §` (at the start of the path, or after a `/`) is right.
    cite = re.compile(r"(?i)[\w./-]*\bdesign(?:\.md)?[ \t]*\u00a7")
    good = re.compile(r"(^|/)docs/design\.md[ \t]*\u00a7$")
    hits = []
    for f, text in tracked_texts():
        for n, line in enumerate(text.splitlines(), 1):
            for m in cite.finditer(line):
                if not good.search(m.group(0)):
                    hits.append(f"{f}:{n}: {m.group(0)!r}")
    assert not hits, (f"{len(hits)} citations that do not name docs/design.md:\n"
                      + "\n".join(hits[:200]))


def test_the_design_doc_exists():
    assert (ROOT / "docs" / "design.md").is_file(), "docs/design.md is missing"
