"""Hostile task files (issue 15): every one gets a clean error at file:line:column, fast.

Each case is one of the defects the mutation fuzzer found (tests/fuzz/): YAML tags with
values that do not fit them, a NUL byte, deep nesting, a self-referencing alias, an alias
bomb, files that are not UTF-8, numbers that overflow the timing. None may end in exit 70
("internal error") or hang.
"""

from __future__ import annotations

import re

import pytest

from tests.conftest import TASKS

REACH = (TASKS / "reach.yaml").read_text()
HEAD = "fondue: 1\nduration: 2\narms: {right: {goal: home}}\n"


def _bomb(levels: int) -> str:
    text = HEAD + "a0: &a0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
    for i in range(1, levels):
        text += f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n"
    return text


def _deep_mapping(depth: int) -> str:
    text = HEAD + "x:\n"
    for i in range(depth):
        text += "  " * (i + 1) + "a:\n"
    return text + "  " * (depth + 1) + "b: 1\n"


CASES = {
    # name: (file text, position L:C or None, a part of the message)
    "float-tag": (REACH.replace("duration: 2.0", "duration: !!float abc"), "7:11", "!!float"),
    "int-tag-key": ("fondue: 1\n!!int xyz: 1\nduration: 2\narms: {right: {goal: home}}\n", "2:1", "!!int"),
    "timestamp-tag": (REACH.replace("duration: 2.0", "duration: !!timestamp notadate"), "7:11",
                      "!!timestamp"),
    "nul-in-comment": ("fondue: 1 # a\0b\nduration: 2\narms: {right: {goal: home}}\n", "1:14",
                       "NUL"),
    "deep-sequence": (HEAD + "x: " + "[" * 494 + "]" * 494 + "\n", "4:", "nested deeper than"),
    "deep-mapping": (_deep_mapping(491), None, "nested deeper than"),
    # deeper than PyYAML's own flow limit (6.0.5 and later refuse it in the scanner)
    "deep-sequence-5000": (HEAD + "x: " + "[" * 5000 + "]" * 5000 + "\n", "4:", "nested deeper than"),
    "self-alias": (HEAD + "x: &a [*a]\n", "4:4", "refers to a list or mapping that contains it"),
    "alias-bomb-7": (_bomb(7), None, "once its aliases are expanded"),
    "alias-bomb-9": (_bomb(9), None, "once its aliases are expanded"),
    "duration-1e308": (REACH.replace("duration: 2.0", "duration: 1e308"), "7:11", "duration"),
    "dt-1e-320": (REACH.replace("duration: 2.0", "duration: 2.0\ndt: 1e-320"), "8:5", "dt"),
    "duration-1e-320": (REACH.replace("duration: 2.0", "duration: 1e-320"), "7:11",
                        "shorter than one knot interval"),
}


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("command", ["validate", "plan"])
def test_hostile_task_gets_a_clean_error(name, command, tmp_path, run_cli):
    text, where, message = CASES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    res = run_cli(command, str(path))
    assert res.code == 2, res.err
    assert "internal error" not in res.err
    errors = [ln for ln in res.err.splitlines() if ": error: " in ln]
    assert errors, res.err
    if where is not None:
        assert any(ln.startswith(f"{path}:{where}") and message in ln for ln in errors), res.err
    else:
        assert any(re.match(rf"{re.escape(str(path))}:\d+:\d+: error: .*{re.escape(message)}", ln)
                   for ln in errors), res.err


@pytest.mark.parametrize("encoding,where,message", [
    ("utf-16", "1:1", "UTF-16"),
    ("latin-1", "1:6", "not UTF-8"),
])
@pytest.mark.parametrize("command", ["validate", "plan"])
def test_a_file_that_is_not_utf8_is_a_file_error(encoding, where, message, command, tmp_path, run_cli):
    path = tmp_path / "enc.yaml"
    path.write_bytes(("# café\n" + REACH).encode(encoding))
    res = run_cli(command, str(path))
    assert res.code == 2, res.err
    assert any(ln.startswith(f"{path}:{where}: error: ") and message in ln
               for ln in res.err.splitlines()), res.err


@pytest.mark.parametrize("replace,where,message", [
    (("duration: 2.0", "duration: 1" + "0" * 400), "7:11", "larger than fondue reads"),
    (("duration: 2.0", "duration: !!bool maybe"), "7:11", "cannot be read as true or false"),
    (("duration: 2.0", "duration: 1e12"), "7:11", "larger than fondue reads (at most 1e+09 s"),
    (("position: [0.55, 0.20, 0.25]", "position: [1e308, 0, 0]"), "16:18", "at most 1000 m"),
])
def test_numbers_beyond_any_quantity_are_refused_where_they_are(replace, where, message, tmp_path,
                                                                run_cli):
    path = tmp_path / "big.yaml"
    path.write_text(REACH.replace(*replace))
    res = run_cli("validate", str(path))
    assert res.code == 2
    assert any(ln.startswith(f"{path}:{where}: error: ") and message in ln
               for ln in res.err.splitlines()), res.err


def test_a_keep_out_centre_at_1e308_is_a_clean_error_not_an_infeasibility(tmp_path, run_cli):
    """It was reported as "infeasible ... misses them by 300", with numpy overflow warnings."""
    path = tmp_path / "far.yaml"
    path.write_text(REACH + "constraints:\n  - {type: keep_out, arm: right, center: [1e308, 0, 0], "
                    "radius: 0.1}\n")
    res = run_cli("plan", str(path))
    assert res.code == 2
    assert "infeasible" not in res.err and "overflow" not in res.err
    assert f"{path}:20:43: error: entry 1 of constraints[0] (keep_out).center = 1e+308 is larger" in res.err


def test_a_file_over_the_size_limit_is_refused_at_once(tmp_path, run_cli):
    from fondue_cli.task.yamlnodes import MAX_BYTES

    path = tmp_path / "huge.yaml"
    path.write_text(HEAD + "".join(f"k{i}: 1\n" for i in range(MAX_BYTES // 8)))
    res = run_cli("validate", str(path))
    assert res.code == 2
    assert f"{path}:1:1: error: the file is larger than fondue reads" in res.err


def test_thousands_of_unknown_keys_are_summarised(tmp_path, run_cli):
    """100 000 unknown keys took 14-30 s: each got a "did you mean" search."""
    from fondue_cli.task.reader import MAX_UNKNOWN_KEYS

    path = tmp_path / "keys.yaml"
    path.write_text(HEAD + "".join(f"k{i}: 1\n" for i in range(20_000)))
    res = run_cli("validate", str(path))
    assert res.code == 2
    errors = [ln for ln in res.err.splitlines() if ": error: " in ln]
    assert len(errors) == MAX_UNKNOWN_KEYS + 1
    assert errors[-1].startswith(f"{path}:{4 + MAX_UNKNOWN_KEYS}:1: error: ")
    assert f"{20_000 - MAX_UNKNOWN_KEYS} more unknown keys in the task file ('k20' … 'k19999')" in errors[-1]


def test_a_scene_that_is_a_directory_is_one_error_at_scene(tmp_path, run_cli):
    """It was reported without file:line after seven follow-on errors."""
    import shutil

    shutil.copytree(TASKS / "scenes", tmp_path / "scenes")
    text = (TASKS / "fondue.yaml").read_text()
    recipe = tmp_path / "fondue.yaml"
    recipe.write_text(text.replace("scene: scenes/fonduebot.yaml", "scene: scenes"))
    line = text.splitlines().index("scene: scenes/fonduebot.yaml") + 1
    res = run_cli("validate", str(recipe))
    assert res.code == 2
    errors = [ln for ln in res.err.splitlines() if ": error: " in ln]
    assert errors == [f"{recipe}:{line}:8: error: the scene scenes is not a file "
                      f"(looked for {tmp_path / 'scenes'})"]
