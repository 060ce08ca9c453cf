"""Fuzz tests of every shipped configuration file, through what reads it.

Seeded mutations of each file of ``config/`` (a key deleted, a wrong type, NaN, inf, a
negative, zero or huge number, a wrong shape, an unknown or duplicated key, an empty or
binary file, a top level that is not a mapping) are run through the reader of that file:
``tendon-grasp quality`` for the study files (a study.yaml next to the mutated copy),
``load_rig_config``, ``load_sim_config``, ``load_campaign``, and the params-file check of the
nodes (and, for a few, the tension_controller as a process). Every outcome is one of

- *clear*: a one-line error naming the mutated file and a key (exit status 2 for the CLI);
- *documented*: accepted, and the mutated value lies within the range documented in the
  comment next to the key in the shipped file (or the comment gives the key a default);
- *failure*: a traceback, an error that does not name the file and key, or a value outside
  its documented range that was accepted.

The documented ranges are read from the shipped files' comments (``[a, b]``, ``(a, b]``,
``{-1, 0, 1}``, ``+-<sibling key>``, ``default``, ``one or more``), so the test also holds the
comments to what the loaders do.
"""

from __future__ import annotations

import contextlib
import io
import math
import random
import re
import shutil
import subprocess
import sys
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from yaml.nodes import MappingNode, ScalarNode, SequenceNode

from tendon_grasp_ros.cli import main as cli_main
from tendon_grasp_ros.commands.campaign import load_campaign
from tendon_grasp_ros.common.config_loader import StrictLoader
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.hardware import load_rig_config
from tendon_grasp_ros.hardware.sim import load_sim_config
from tendon_grasp_ros.nodes.params_check import check_params_file

SEED = 20240612
CONFIG = config_dir()
STUDY_FILES = ("study.yaml", "finger.yaml", "grasps.yaml", "designs.yaml")
PARAMS_FILES = {
    "tension_controller.yaml": "tension_controller",
    "jr3.yaml": "jr3_node",
    "theory_node.yaml": "theory_node",
    "experiment_node.yaml": "experiment_node",
}
#: Leaf mutations drawn per file (on top of the file-level, unknown- and duplicate-key ones).
BUDGET = {
    "study.yaml": 8,
    "finger.yaml": 16,
    "grasps.yaml": 26,
    "designs.yaml": 26,
    "campaign.yaml": 8,
    "rig.yaml": 30,
    "sim.yaml": 30,
    "tension_controller.yaml": 30,
    "jr3.yaml": 10,
    "theory_node.yaml": 8,
    "experiment_node.yaml": 20,
}
#: Mappings whose keys are names (grasp, design, tendon): their entries share one doc.
NAMED = {"grasps", "designs", "channels"}
#: Params-file mutations also run through ``python -m ...tension_controller`` as a process.
PROCESS_CASES = 3


# --------------------------------------------------------------------------- documentation


@dataclass
class Doc:
    """What the comment next to a key documents."""

    text: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: frozenset | None = None
    within: str | None = None  # "+-<sibling key>": each element within that sibling's
    optional: bool = False
    any_length: bool = False

    @property
    def numeric(self) -> bool:
        return self.lo is not None or self.choices is not None or self.within is not None


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"([\[(])\s*({_NUM})\s*,\s*({_NUM})\s*([\])])")
_CHOICES = re.compile(r"\{([^}]*)\}")
_WITHIN = re.compile(r"\+-(\w+)")


def parse_doc(comment: str) -> Doc:
    doc = Doc(comment)
    m = _RANGE.search(comment)
    if m:
        doc.lo, doc.hi = float(m.group(2)), float(m.group(3))
        doc.lo_open, doc.hi_open = m.group(1) == "(", m.group(4) == ")"
    m = _CHOICES.search(comment)
    if m:
        doc.choices = frozenset(float(x) for x in m.group(1).replace("+", "").split(","))
    m = _WITHIN.search(comment)
    if m:
        doc.within = m.group(1)
    doc.optional = bool(re.search(r"\bdefault\b", comment))
    doc.any_length = "one or more" in comment
    return doc


def comment_of(lines: list[str], line: int) -> str:
    """The comment on ``line`` (0-based) and the comment-only lines continuing it."""
    text = lines[line]
    col = text.find("#")
    if col < 0:
        return ""
    out = [text[col + 1 :].strip()]
    for nxt in lines[line + 1 :]:
        if nxt.strip().startswith("#") and nxt.find("#") == col:
            out.append(nxt[col + 1 :].strip())
        else:
            break
    return " ".join(out)


def norm(path: tuple) -> str:
    """``grasps.grasp_1.fingers[0].mu`` -> ``grasps.*.fingers[].mu``."""
    out = ""
    for i, part in enumerate(path):
        if isinstance(part, int):
            out += "[]"
        else:
            name = "*" if i > 0 and path[i - 1] in NAMED else str(part)
            out += f".{name}" if out else name
    return out


@dataclass
class Entry:
    """A place in a YAML file: a mapping key with its value, or a sequence item."""

    path: tuple
    node: Any  # the value node
    key_node: Any = None  # for mapping entries
    parent: Any = None  # the mapping node holding the key


def walk(node, path: tuple = (), parent=None, key_node=None):
    yield Entry(path, node, key_node, parent)
    if isinstance(node, MappingNode):
        for k, v in node.value:
            yield from walk(v, (*path, k.value), node, k)
    elif isinstance(node, SequenceNode):
        for i, v in enumerate(node.value):
            yield from walk(v, (*path, i))


def docs_of(text: str) -> dict[str, Doc]:
    """Normalized path -> the first documentation found for it in the file."""
    lines = text.splitlines()
    docs: dict[str, Doc] = {}
    for e in walk(yaml.compose(text, Loader=StrictLoader)):
        if not e.path:
            continue
        mark = e.key_node.start_mark if e.key_node is not None else e.node.start_mark
        comment = comment_of(lines, mark.line)
        key = norm(e.path)
        if comment and key not in docs:
            doc = parse_doc(comment)
            if doc.numeric or doc.optional or doc.any_length:
                docs[key] = doc
    return docs


def lookup(docs: dict[str, Doc], path: tuple) -> Doc | None:
    """The doc of ``path``, or of the vector it is an element of."""
    key = norm(path)
    while True:
        if key in docs:
            return docs[key]
        if not key.endswith("[]"):
            return None
        key = key[:-2]


def get(data: Any, path: tuple) -> Any:
    for part in path:
        data = data[part]
    return data


# --------------------------------------------------------------------------- mutations


@dataclass
class Mutation:
    file: str
    kind: str
    where: str
    data: bytes
    documented: bool  # accepting it is what the documentation allows

    @property
    def name(self) -> str:
        return f"{self.file}:{self.kind}:{self.where}"


def _num_text(value: float, as_int: bool) -> str:
    return str(int(value)) if as_int else repr(float(value))


def _within_doc(doc: Doc | None, value: Any, data: Any, path: tuple) -> bool:
    """Whether a numeric ``value`` at ``path`` is within the documented range."""
    if doc is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    if not math.isfinite(value):
        return False
    if doc.choices is not None:
        return float(value) in doc.choices
    if doc.within is not None:
        sibling = get(data, path[:-2])[doc.within]
        bound = sibling[path[-1]] if isinstance(path[-1], int) else sibling
        return abs(value) <= bound
    if doc.lo is None:
        return False
    if value < doc.lo or (doc.lo_open and value == doc.lo):
        return False
    return not (value > doc.hi or (doc.hi_open and value == doc.hi))


def _end(node) -> int:
    """Where ``node``'s own text ends: a block collection ends with its last value, not at
    the next token (which would take that token's indentation with it)."""
    if isinstance(node, MappingNode) and node.value and not node.flow_style:
        return _end(node.value[-1][1])
    if isinstance(node, SequenceNode) and node.value and not node.flow_style:
        return _end(node.value[-1])
    return node.end_mark.index


def _replace(text: str, node, new: str) -> str:
    return text[: node.start_mark.index] + new + text[_end(node) :]


def _typo(name: str, rng: random.Random, taken: set) -> str:
    for _ in range(20):
        i = rng.randrange(len(name))
        choice = rng.choice(["double", "drop", "append"])
        if choice == "double":
            new = name[: i + 1] + name[i] + name[i + 1 :]
        elif choice == "drop" and len(name) > 3:
            new = name[:i] + name[i + 1 :]
        else:
            new = name + "_x"
        if new not in taken and new:
            return new
    return name + "_unknown"


def mutations_of(file: str, rng: random.Random) -> list[Mutation]:
    """The seeded mutations of one shipped file."""
    text = (CONFIG / file).read_text()
    data = yaml.load(text, Loader=StrictLoader)
    docs = docs_of(text)
    root = yaml.compose(text, Loader=StrictLoader)
    entries = [e for e in walk(root) if e.path]
    params = file in PARAMS_FILES
    out = [
        Mutation(file, "empty file", "", b"", False),
        Mutation(file, "empty file", "comments only", b"# nothing here\n", False),
        Mutation(file, "binary", "", b"\xff\xfe" + rng.randbytes(62), False),
        Mutation(file, "binary", "NUL bytes", b"a: \x00\x01\x02\n", False),
        Mutation(file, "wrong shape", "top level", b"- 1\n- 2\n", False),
    ]

    def add(kind: str, e: Entry, new_text: str, documented: bool) -> None:
        out.append(Mutation(file, kind, norm(e.path) + f" {e.path}", new_text.encode(),
                            documented))  # fmt: skip

    leaves: list[tuple[str, Entry, str, bool]] = []
    for e in entries:
        value = get(data, e.path)
        doc = lookup(docs, e.path)
        if e.key_node is not None and e.parent.flow_style is False:
            parent_doc = lookup(docs, e.path[:-1]) if len(e.path) > 1 else None
            in_params = params and "ros__parameters" in e.path[:-1]
            ok = bool(
                (doc and doc.optional)
                or in_params
                or (
                    len(e.path) > 1
                    and e.path[-2] in NAMED
                    and parent_doc
                    and parent_doc.any_length
                )
            )
            deleted = text[: e.key_node.start_mark.index] + text[_end(e.node) :]
            leaves.append(("key deleted", e, deleted, ok))
        if isinstance(e.node, ScalarNode):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                leaves.append(("wrong type", e, _replace(text, e.node, "12345"), False))
                continue
            as_int = isinstance(value, int)
            negative = -value if value > 0 else value - 1
            for kind, new in (
                ("zero", 0),
                ("negative", negative),
                ("huge", 10**12 if as_int else 1e12),
            ):
                if new == value:
                    continue
                new_text = "1.0e12" if kind == "huge" and not as_int else _num_text(new, as_int)
                ok = _within_doc(doc, new, data, e.path)
                leaves.append((kind, e, _replace(text, e.node, new_text), ok))
            if not as_int:
                leaves.append(("nan", e, _replace(text, e.node, ".nan"), False))
                leaves.append(("inf", e, _replace(text, e.node, rng.choice([".inf", "-.inf"])),
                               False))  # fmt: skip
            leaves.append(("wrong type", e, _replace(text, e.node, '"abc"'), False))
        elif (
            isinstance(e.node, SequenceNode)
            and e.node.value
            and all(isinstance(v, ScalarNode) for v in e.node.value)
        ):
            items = e.node.value
            last = items[-1]
            item = text[last.start_mark.index : last.end_mark.index]
            if e.node.flow_style:
                extra = ", " + item
            else:  # a block sequence: a new "- item" line under the last one
                line_start = text.rfind("\n", 0, last.start_mark.index) + 1
                dash = text.rfind("-", line_start, last.start_mark.index) - line_start
                extra = "\n" + " " * dash + "- " + item
            if len(items) > 1:  # the last item dropped: documented where any length is
                shorter = text[: items[-2].end_mark.index] + text[last.end_mark.index :]
                leaves.append(("wrong shape", e, shorter, bool(doc and doc.any_length)))
            elif e.node.flow_style:
                shorter = text[: last.start_mark.index] + text[last.end_mark.index :]
                leaves.append(("wrong shape", e, shorter, False))
            longer = text[: last.end_mark.index] + extra + text[last.end_mark.index :]
            leaves.append(("wrong shape", e, longer, False))  # a repeat or one too many
            leaves.append(("wrong type", e, _replace(text, e.node, "7"), False))
        elif isinstance(e.node, MappingNode):
            leaves.append(("wrong type", e, _replace(text, e.node, "7"), False))
    for kind, e, new_text, ok in rng.sample(leaves, min(BUDGET[file], len(leaves))):
        add(kind, e, new_text, ok)
    # unknown and duplicate keys, in mappings of block style
    maps = [e for e in walk(root) if isinstance(e.node, MappingNode) and e.node.value]
    for e in rng.sample(maps, min(2, len(maps))):
        first = e.node.value[0][0]
        taken = {k.value for k, _ in e.node.value}
        new_key = _typo(str(rng.choice(sorted(taken, key=str))), rng, taken)
        col = first.start_mark.column
        sep = ", " if e.node.flow_style else "\n" + " " * col
        value = "1.0" if params else "1"
        new_text = text[: first.start_mark.index] + f"{new_key}: {value}{sep}" + text[
            first.start_mark.index :]  # fmt: skip
        out.append(Mutation(file, "unknown key", f"{norm(e.path) or '<top>'}.{new_key}",
                            new_text.encode(), False))  # fmt: skip
    scalars = [
        e for e in entries
        if e.key_node is not None and isinstance(e.node, ScalarNode) and not e.parent.flow_style
    ]  # fmt: skip
    for e in rng.sample(scalars, min(2, len(scalars))):
        col = e.key_node.start_mark.column
        line = f"{e.key_node.value}: {text[e.node.start_mark.index : e.node.end_mark.index]}"
        new_text = text[: e.key_node.start_mark.index] + line + "\n" + " " * col + text[
            e.key_node.start_mark.index :]  # fmt: skip
        out.append(Mutation(file, "duplicate key", norm(e.path), new_text.encode(), False))
    return out


def all_mutations() -> list[Mutation]:
    rng = random.Random(SEED)
    return [m for file in BUDGET for m in mutations_of(file, rng)]


# --------------------------------------------------------------------------- readers


@dataclass
class Outcome:
    accepted: bool
    message: str = ""
    traceback: str = ""


def _call(fn, *args) -> Outcome:
    try:
        fn(*args)
    except ValueError as err:  # ConfigError is a ValueError
        return Outcome(False, str(err))
    except Exception:
        return Outcome(False, "", traceback.format_exc())
    return Outcome(True)


def run_mutation(m: Mutation, tmp: Path) -> tuple[Outcome, Path]:
    """Write the mutated file next to copies of the others and run what reads it."""
    case = tmp / re.sub(r"[^A-Za-z0-9_.-]+", "_", m.name)[:120]
    case.mkdir(parents=True, exist_ok=True)
    target = case / m.file
    if m.file in STUDY_FILES:
        for f in STUDY_FILES:
            shutil.copy(CONFIG / f, case / f)
        target.write_bytes(m.data)
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                status = cli_main(["quality", str(case / "study.yaml")])
        except BaseException:  # a traceback, or SystemExit from deep inside
            return Outcome(False, "", traceback.format_exc()), target
        if status == 0:
            return Outcome(True), target
        if status == 2:
            return Outcome(False, err.getvalue().strip()), target
        return Outcome(False, "", f"exit status {status}: {err.getvalue()}"), target
    target.write_bytes(m.data)
    if m.file == "rig.yaml":
        shutil.copy(CONFIG / "tendon_rig.dbc", case / "tendon_rig.dbc")
        return _call(load_rig_config, target), target
    if m.file == "sim.yaml":
        return _call(load_sim_config, target), target
    if m.file == "campaign.yaml":
        return _call(load_campaign, str(target)), target
    return _call(check_params_file, str(target), [PARAMS_FILES[m.file]]), target


def classify(m: Mutation, outcome: Outcome, target: Path) -> str:
    """``clear``, ``documented``, or the failure: ``traceback``, ``unclear``, ``silent``."""
    if outcome.traceback:
        return "traceback"
    if outcome.accepted:
        return "documented" if m.documented else "silent"
    msg = outcome.message
    names_file = str(target) in msg or str(target.resolve()) in msg
    if "\n" in msg or not names_file or "key '" not in msg or "Traceback" in msg:
        return "unclear"
    return "clear"


# --------------------------------------------------------------------------- tests


def test_every_mutation_of_every_config_is_a_clear_error_or_documented(tmp_path) -> None:
    mutations = all_mutations()
    assert len(mutations) >= 100
    assert {m.file for m in mutations} == set(BUDGET)
    assert set(BUDGET) >= {p.name for p in CONFIG.glob("*.yaml")}, "a shipped file is not fuzzed"
    tally: Counter = Counter()
    per_file: dict[str, Counter] = {}
    failures = []
    for m in mutations:
        outcome, target = run_mutation(m, tmp_path)
        verdict = classify(m, outcome, target)
        tally[verdict] += 1
        per_file.setdefault(m.file, Counter())[verdict] += 1
        if verdict not in ("clear", "documented"):
            failures.append(
                f"{verdict}: {m.name}: {outcome.message or outcome.traceback or 'accepted'}"
            )
    print(f"\nconfig fuzz (seed {SEED}): {len(mutations)} mutations: " + ", ".join(
        f"{k} {v}" for k, v in sorted(tally.items())))  # fmt: skip
    for file, counts in per_file.items():
        print(f"  {file:<26} " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    kinds = Counter(m.kind for m in mutations)
    print("  kinds: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    assert not failures, f"{len(failures)} failures:\n" + "\n".join(failures)
    assert tally["clear"] + tally["documented"] == len(mutations)


def test_every_number_of_the_shipped_files_has_a_documented_range() -> None:
    missing = []
    for file in BUDGET:
        text = (CONFIG / file).read_text()
        data = yaml.load(text, Loader=StrictLoader)
        docs = docs_of(text)
        for e in walk(yaml.compose(text, Loader=StrictLoader)):
            value = get(data, e.path) if e.path else None
            if (
                isinstance(e.node, ScalarNode)
                and not isinstance(value, bool)
                and isinstance(value, (int, float))
            ):
                doc = lookup(docs, e.path)
                if doc is None or not doc.numeric:
                    missing.append(f"{file}: {norm(e.path)}")
    assert not missing, "numbers without a documented range:\n" + "\n".join(missing)


@pytest.mark.parametrize("file", sorted(PARAMS_FILES))
def test_params_files_document_the_nodes_ranges(file: str) -> None:
    """The range in each comment of a params file is the one its node declares."""
    from tendon_grasp_ros.nodes.params import node_tables

    table = node_tables()[PARAMS_FILES[file]]
    text = (CONFIG / file).read_text()
    docs = docs_of(text)
    node = PARAMS_FILES[file]
    for p in table.params:
        doc = docs.get(f"{node}.ros__parameters.{p.name}")
        if p.low is None or doc is None:
            continue
        assert (doc.lo, doc.hi, doc.lo_open, doc.hi_open) == (p.low, p.high, False, False), (
            f"{file}: {p.name}: the comment says {doc.text!r}, the node [{p.low}, {p.high}]"
        )


def test_a_refused_params_file_ends_the_controller_with_one_line(tmp_path) -> None:
    """A few refused mutations of tension_controller.yaml, through the node as a process."""
    rng = random.Random(SEED + 1)
    refused = []
    for m in mutations_of("tension_controller.yaml", rng):
        outcome, target = run_mutation(m, tmp_path / "check")
        if classify(m, outcome, target) == "clear":
            refused.append(m)
    picks = rng.sample(refused, PROCESS_CASES)
    for m in picks:
        target = tmp_path / "process" / f"{len(list(tmp_path.glob('process/*')))}.yaml"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(m.data)
        done = subprocess.run(
            [sys.executable, "-m", "tendon_grasp_ros.nodes.tension_controller", "--ros-args",
             "--params-file", str(target), "-p", "driver:=sim"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        assert done.returncode == 2, (m.name, done.stderr)
        assert "Traceback" not in done.stderr, (m.name, done.stderr)
        assert len(lines) == 1, (m.name, done.stderr)
        assert (
            lines[0].startswith("tension_controller: cannot start: ") and str(target) in lines[0]
        )
        assert "key '" in lines[0], lines[0]


@pytest.mark.parametrize(
    ("file", "old", "new", "said"),
    [
        ("study.yaml", "design: naive_2n", "design: naive_2n\ndesign: best_2n_optimized",
         "key 'design': is given twice, on lines"),
        ("finger.yaml", "a_m: 0.050", "a_m: 1.0e12", "key 'finger.links[1].a_m': expected"),
        ("grasps.yaml", "mu: 0.5 ", "mu: 1e12 ", "key 'grasps.grasp_1.mu': expected"),
        ("grasps.yaml", "mu: 0.5 ", "mux: 0.5", "key 'grasps.grasp_1.mu': is missing"),
        ("designs.yaml", "tension_sum_n: 60.0", "tension_sum_n: 1e12",
         "key 'designs.naive_2n.tension_sum_n': expected a finite number in (0, 1000] N"),
        ("designs.yaml", "    pulleys: L ", "    pulley: L ",
         "key 'designs.naive_2n.pulleys': is missing (did you mean it by 'pulley'?)"),
    ],
)  # fmt: skip
def test_the_reported_mutations_are_refused(tmp_path, capsys, file, old, new, said) -> None:
    """The examples of the tester's report: each one line, exit status 2, naming the file."""
    for f in STUDY_FILES:
        shutil.copy(CONFIG / f, tmp_path / f)
    text = (tmp_path / file).read_text()
    assert old in text
    (tmp_path / file).write_text(text.replace(old, new, 1))
    assert cli_main(["quality", str(tmp_path / "study.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(tmp_path / file) in err and said in err, err


def test_a_grasp_with_one_finger_and_a_binary_study_are_refused(tmp_path, capsys) -> None:
    for f in STUDY_FILES:
        shutil.copy(CONFIG / f, tmp_path / f)
    data = yaml.safe_load((tmp_path / "grasps.yaml").read_text())
    data["grasps"]["grasp_1"]["fingers"].pop()
    (tmp_path / "grasps.yaml").write_text(yaml.safe_dump(data))
    assert cli_main(["quality", str(tmp_path / "study.yaml")]) == 2
    err = capsys.readouterr().err
    assert "key 'grasps.grasp_1.fingers': has 1 entry; expected a list of 2 mappings" in err
    (tmp_path / "study.yaml").write_bytes(bytes(range(128, 256)))
    assert cli_main(["quality", str(tmp_path / "study.yaml")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'study.yaml'}: key '<file>': is not UTF-8 text" in err, err


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("/tension_controller:\n  ros__parameters:\n    rate_hz: 5000.0\n",
         "key '/tension_controller.ros__parameters.rate_hz': expected a value in [10, 1000]"),
        ("lab:\n  tension_controller:\n    ros__parameters:\n      rate_hz: 100\n",
         "key 'lab.tension_controller.ros__parameters.rate_hz': expected a floating-point"),
        ("/**:\n  ros__parameters:\n    use_sim_time: true\n    rate_hz: 1.0\n",
         "key '/**.ros__parameters.rate_hz': expected a value in [10, 1000]"),
        ("/**:\n  ros__parameters:\n    rate_hzz: 100.0\n", "did you mean 'rate_hz'?"),
        ("tension_controler:\n  ros__parameters:\n    rate_hz: 100.0\n",
         "did you mean 'tension_controller'?"),
        ("tension_controller:\n  ros__parameters:\n    tendon_names: [f1_t1, f1_t2]\n"
         "    motor_channels: [0]\n", "expected one per name"),
        ("tension_controller:\n  ros__parameters:\n    tension_ceiling_n: [28.0, 28.0]\n",
         "has 2 values for 12 tendons"),
        ("tension_controller:\n  ros__parameters:\n    rate_hz: [1, a]\n",
         "expected a floating-point number"),
        ("theory_node:\n  ros__parameters:\n    design: best_2n_optimised\n",
         "'best_2n_optimised': is not a design of"),
    ],
)  # fmt: skip
def test_params_file_sections_and_checks(tmp_path, text: str, said: str) -> None:
    f = tmp_path / "params.yaml"
    f.write_text(text)
    with pytest.raises(ValueError) as info:
        check_params_file(str(f), ["tension_controller", "theory_node"])
    assert str(f) in str(info.value) and said in str(info.value), str(info.value)


def test_params_file_sections_that_are_fine(tmp_path) -> None:
    f = tmp_path / "params.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: true\n"
        "recorder_gui:\n  ros__parameters:\n    anything: 1\n"  # a node of another package
        "/lab/tension_controller:\n  ros__parameters:\n    rate_hz: 200.0\n"
        "    qos_overrides:\n      /tendons/tension:\n        publisher:\n          depth: 10\n"
    )
    values = check_params_file(str(f), ["tension_controller"])
    assert values["tension_controller"]["rate_hz"] == 200.0


def test_a_wildcard_section_is_checked_against_the_node_it_is_given_to(tmp_path) -> None:
    """``ros2 launch`` gives a node its parameters as a ``/**`` section: the experiment
    node's own pass its table (and, as another node's, the rig nodes' check; a name no node
    declares is refused by both); a value out of the experiment node's range or choices is
    refused, naming the file and the key."""
    f = tmp_path / "launch_params.yaml"
    f.write_text("/**:\n  ros__parameters:\n    exit_when_done: true\n    max_steps: 24\n")
    values = check_params_file(str(f), ["experiment_node"])["experiment_node"]
    assert values["exit_when_done"] is True and values["max_steps"] == 24
    assert check_params_file(str(f), ["tension_controller"]) == {}
    f.write_text("/**:\n  ros__parameters:\n    exit_when_dome: true\n")
    for node in ("tension_controller", "experiment_node"):
        with pytest.raises(ValueError, match=r"exit_when_dome': is not a.*'exit_when_done'"):
            check_params_file(str(f), [node])
    for text, words in [
        ("max_steps: -3", "max_steps"),
        ("subset: everything", "informative"),
        ("hold_s: 0.0", "hold_s"),
        ("min_sample_fraction: 1.5", "min_sample_fraction"),
        ("hold_s: .nan", "hold_s"),
    ]:
        f.write_text(f"experiment_node:\n  ros__parameters:\n    {text}\n")
        with pytest.raises(ValueError, match=words) as err:
            check_params_file(str(f), ["experiment_node"])
        assert str(f) in str(err.value)
