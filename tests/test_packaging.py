"""A wheel built from the repo carries what the installed plugin runs, and works outside the repo."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("pytest_wmrobust-*.whl")
    return path


@pytest.mark.slow  # builds a wheel
def test_wheel_carries_suites_fixtures_models_and_the_entry_point(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for folder in ("pytest_wmrobust", "suites", "fixtures", "models"):
        shipped = {
            p.relative_to(ROOT / folder).as_posix()
            for p in (ROOT / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts
        }
        prefix = "pytest_wmrobust/" if folder == "pytest_wmrobust" else f"pytest_wmrobust/{folder}/"
        inside = {n.removeprefix(prefix) for n in names if n.startswith(prefix)}
        assert shipped and shipped <= inside, (folder, sorted(shipped - inside))
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "wmrobust = pytest_wmrobust.plugin" in zipfile.ZipFile(wheel).read(entry_points).decode()


@pytest.mark.slow  # builds a wheel
def test_installed_wheel_runs_from_an_empty_directory(wheel, tmp_path):
    target, empty = tmp_path / "site", tmp_path / "empty"
    empty.mkdir()
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    where = subprocess.run(
        [sys.executable, "-c", "import pytest_wmrobust.suites as s; print(s.__file__)"],
        cwd=empty,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert where.startswith(str(target))
    helped = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:benchmark", "--help"],
        cwd=empty,
        env=env,
        capture_output=True,
        text=True,
    )
    assert helped.returncode == 0 and "--wm=MODEL" in helped.stdout
    assert not any(empty.iterdir())  # pytest-benchmark (not ours) would write .benchmarks, hence -p no:benchmark


@pytest.mark.parametrize("folder", ["suites", "fixtures", "models"])
def test_top_level_folders_import_under_the_package_name_only(folder):
    """From the repo root, ``import models`` would give a second class object per file: it is refused, by name."""
    code = f"import pytest_wmrobust.{folder}\ntry:\n    import {folder}\nexcept ImportError as e:\n    print(e)\n"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert f"is the package pytest_wmrobust.{folder}; import it under that name, not '{folder}'" in out


@pytest.mark.slow
def test_a_suite_file_is_collected_under_its_package_name(pytester):
    """pytest's own import would call the repo's suite file ``suites.sensing``; the plugin imports the package's."""
    pytester.makeconftest("""
        import sys
        def pytest_collection_finish(session):
            print("MODULES", sorted(m for m in sys.modules if m.endswith("sensing")))
    """)
    result = pytester.runpytest_subprocess(
        "--wm=dinowm", "--suite=sensing", "--collect-only", "-q", "-s", "--wm-tasks=1", "-p", "no:cacheprovider"
    )
    assert result.ret == 0, result.stdout.str()
    result.stdout.fnmatch_lines(["MODULES ['pytest_wmrobust.suites.sensing']"])
