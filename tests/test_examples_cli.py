"""`fondue examples [DIR]`: the examples, their scene and schemas copied into a folder that
works on its own (issue 14, item 1; tests/test_wheel.py runs it from an installed wheel)."""

from __future__ import annotations

from pathlib import Path

from fondue_cli.commands.examples import EXAMPLES, example_files
from fondue_cli.task.load import load_task
from fondue_cli.task.recipe import is_recipe, load_recipe

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_examples_are_the_checkouts_tasks():
    assert (ROOT / "tasks").resolve() == EXAMPLES.resolve()  # tasks/ is a symlink to them
    names = {str(p) for p in example_files()}
    assert {"fondue.yaml", "reach.yaml", "scenes/fonduebot.yaml", "schemas/task.schema.json",
            "schemas/recipe.schema.json", "schemas/scene.schema.json"} <= names
    assert len(names) >= 15


def test_examples_copies_a_folder_that_works_on_its_own(run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = run_cli("examples")  # into ./fondue-examples
    assert res.code == 0, res.err
    out = tmp_path / "fondue-examples"
    n = len(example_files())
    assert f"copied {n} of {n} files into fondue-examples" in res.out
    assert "fondue run fondue-examples/fondue.yaml" in res.out
    for rel in example_files():
        assert (out / rel).read_bytes() == (EXAMPLES / rel).read_bytes(), rel
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary file left
    recipe = load_recipe(out / "fondue.yaml", check_reach=False)  # finds its scene beside it
    assert recipe.scene.name == "fonduebot" and Path(recipe.scene.file).parent == out / "scenes"
    tasks = [p for p in sorted(out.glob("*.yaml")) if not is_recipe(p)]
    assert len(tasks) == 10 and all(load_task(p, check_reach=False).arms for p in tasks)


def test_examples_keeps_a_changed_file_unless_forced(run_cli, tmp_path):
    out = tmp_path / "ex"
    out.mkdir()
    (out / "reach.yaml").write_text("# mine\n")
    res = run_cli("examples", str(out))
    assert res.code == 1
    assert f"{out / 'reach.yaml'} exists and differs from the example" in res.err
    assert "add --force to replace" in res.err
    assert [p.name for p in out.iterdir()] == ["reach.yaml"]  # nothing else written either
    assert (out / "reach.yaml").read_text() == "# mine\n"
    res = run_cli("examples", str(out), "--force")
    assert res.code == 0, res.err
    assert (out / "reach.yaml").read_bytes() == (EXAMPLES / "reach.yaml").read_bytes()
    assert f"copied {len(example_files())} of {len(example_files())} files" in res.out


def test_examples_into_a_file_is_a_message(run_cli, tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    res = run_cli("examples", str(target))
    assert res.code == 2 and "is a file" in res.err and "Traceback" not in res.err
    (tmp_path / "ex").mkdir()
    (tmp_path / "ex" / "scenes").write_text("x")  # where the scene goes
    res = run_cli("examples", str(tmp_path / "ex"))
    assert res.code == 1 and "cannot create" in res.err and "Traceback" not in res.err
