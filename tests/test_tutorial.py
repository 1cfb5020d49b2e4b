"""The notebooks' shared helpers: the fast flag, the data folder, references and solutions."""

import pytest

from litebot import tutorial


@pytest.mark.parametrize("value, expected", [(None, False), ("", False), ("0", False),
                                             ("false", False), ("No", False), ("1", True),
                                             ("yes", True)])
def test_fast_reads_the_flag_one_way(monkeypatch, value, expected):
    if value is None:
        monkeypatch.delenv(tutorial.FAST_ENV, raising=False)
    else:
        monkeypatch.setenv(tutorial.FAST_ENV, value)
    assert tutorial.fast() is expected
    assert tutorial.pick("full", "short") == ("short" if expected else "full")


def test_data_dir_finds_the_corpus():
    assert (tutorial.data_dir("demos") / "mug").is_dir()


def test_references_are_linked_and_unknown_keys_named():
    text = tutorial.references("kabsch1976", "bian2017")
    assert text.count("\n") == 1 and "https://doi.org/10.1107/S0567739476001873" in text
    with pytest.raises(KeyError, match="kabsch1976"):
        tutorial.references("nobody2020")


def test_solutions_are_the_python_blocks_inside_details():
    cell = ("Exercise\n```python\nnot_a_solution()\n```\n<details><summary>Solution</summary>\n\n"
            "```python\nx = 1\nassert x == 1\n```\n</details>\n<details>\n```python\ny = 2\n```"
            "\n</details>")
    assert tutorial.solutions(cell) == ["x = 1\nassert x == 1\n", "y = 2\n"]


def test_solutions_go_in_as_tagged_cells_and_come_out_again():
    import nbformat

    from litebot.tutorial import SOLUTION_TAG, with_solutions, without_solutions

    exercise = ("1. Add them.\n<details><summary>Solution</summary>\n\n```python\nx = 1 + 1\n"
                "assert x == 2\n```\n\n```python\nassert x * x == 4\n```\n</details>")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("y = 3"),
                                         nbformat.v4.new_markdown_cell(exercise),
                                         nbformat.v4.new_code_cell("assert y == 3")])
    solved = with_solutions(nb)
    assert [c.cell_type for c in solved.cells] == ["code", "markdown", "code", "code", "code"]
    assert [c.source for c in solved.cells[2:4]] == ["x = 1 + 1\nassert x == 2\n", "assert x * x == 4\n"]
    assert all(c.metadata["tags"] == [SOLUTION_TAG] for c in solved.cells[2:4])
    assert len(nb.cells) == 3  # the original is left as it was
    solved.cells[0].outputs = [nbformat.v4.new_output("stream", text="ran")]
    back = without_solutions(solved)
    assert [c.source for c in back.cells] == [c.source for c in nb.cells]
    assert back.cells[0].outputs == solved.cells[0].outputs  # outputs kept
