"""Users' modules and `package.module:attr` references: found, loaded, or refused clearly."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from rta_ablation.user_code import UserCodeError, file_label, import_modules, load_reference


def test_a_reference_names_a_class_or_function_of_a_module() -> None:
    from tests.envs.test_user_env import DoubleIntegratorEnv

    assert load_reference("tests.envs.test_user_env:DoubleIntegratorEnv") is DoubleIntegratorEnv
    # A dotted attribute reaches into a class.
    assert load_reference("tests.envs.test_user_env:DoubleIntegratorEnv.reset") is (
        DoubleIntegratorEnv.reset
    )


@pytest.mark.parametrize(
    ("reference", "message"),
    [
        ("tests.envs.test_user_env:", "is not a reference of the form package.module:attr"),
        (":DoubleIntegratorEnv", "is not a reference of the form package.module:attr"),
        ("tests.envs.test_user_env:Double-Integrator", "is not a reference of the form"),
        ("tests.envs.test_user_env:Nope", "module 'tests.envs.test_user_env' has no attribute"),
        ("tests.user_code_example:ENV_ID", "ENV_ID is a str, not a class or function"),
        ("no_such_module_4711:make", "cannot import module 'no_such_module_4711': Module"),
    ],
)
def test_bad_references_say_what_is_wrong(reference: str, message: str) -> None:
    with pytest.raises(UserCodeError, match=message):
        load_reference(reference)


def test_modules_are_found_in_the_current_folder_and_their_errors_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # As under the `rta-ablate` console script, whose sys.path lacks the current folder.
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", os.getcwd())])
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study_envs_4711.py").write_text("REGISTERED = True\n", encoding="utf-8")
    (tmp_path / "broken_envs_4711.py").write_text("1 / 0\n", encoding="utf-8")
    for name in ("study_envs_4711", "broken_envs_4711"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    import_modules(["study_envs_4711"])
    assert sys.modules["study_envs_4711"].REGISTERED
    with pytest.raises(
        UserCodeError,
        match="cannot import module 'broken_envs_4711': ZeroDivisionError: division by zero",
    ):
        import_modules(["broken_envs_4711"])
    with pytest.raises(UserCodeError, match="must be a module name, got 3"):
        import_modules([3])  # type: ignore[list-item]


def test_file_labels_keep_the_study_names_and_replace_separators() -> None:
    assert file_label("docking2d_ppo_implicit_asif") == "docking2d_ppo_implicit_asif"
    assert file_label("my_pkg.envs:make_env") == "my_pkg.envs-make_env"
    assert file_label("my_project/Cart-v0") == "my_project-Cart-v0"
