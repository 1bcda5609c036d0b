"""The one build step pyproject.toml cannot declare: two files at the top of site-packages, so that
``gymnasium.make("dpbench/Pendubot-v0")`` works after installing alone (scoring/gym_hook.py says how).

* ``dpbench_gym_hook.py``: a copy of scoring/gym_hook.py (a module of its own: the start-up line imports it
  without running ``scoring/__init__.py``);
* ``dpbench_gym_hook.pth``: its one line, run by ``site`` at every interpreter start-up.

A wheel gets them from build_lib (its root is the top of purelib); an editable install (PEP 660: pip install -e .)
builds nothing into build_lib that it installs, so they are written into the editable wheel itself, where
setuptools puts the files installed as they are. Either way they are in the install's RECORD: pip uninstall removes
them. tests/test_wheel.py and tests/test_gym_hook.py check both installs.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HOOK_SOURCE = Path(__file__).resolve().parent / "scoring" / "gym_hook.py"
HOOK_MODULE = "dpbench_gym_hook.py"
PTH_FILE = "dpbench_gym_hook.pth"
PTH_LINE = "import dpbench_gym_hook; dpbench_gym_hook.install()\n"


class BuildPyWithGymHook(build_py):
    def _hook_dir(self) -> Path:
        # editable: install_lib is the unpacked editable wheel (setuptools' editable_wheel sets it so)
        return Path(self.get_finalized_command("install").install_lib if self.editable_mode else self.build_lib)

    def run(self) -> None:
        super().run()
        target = self._hook_dir()
        target.mkdir(parents=True, exist_ok=True)
        self.copy_file(str(HOOK_SOURCE), str(target / HOOK_MODULE), preserve_mode=False)
        (target / PTH_FILE).write_text(PTH_LINE)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = super().get_outputs(include_bytecode)
        if self.editable_mode:  # not files of build_lib (an editable strategy would link them from there)
            return outputs
        return [*outputs, *(str(Path(self.build_lib) / name) for name in (HOOK_MODULE, PTH_FILE))]


setup(cmdclass={"build_py": BuildPyWithGymHook})
