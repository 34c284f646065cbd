"""The tree shows what may run on a robot: ``firmware/`` and ``link/`` (installed as
``agc.firmware`` and ``agc.link``), and the robot image holds exactly that, never the harness
or the radio emulator."""

import ast
import re
import zipfile
from pathlib import Path

from agc.firmware.build import build

ROOT = Path(__file__).resolve().parent.parent
ROBOT_SIDE = ("firmware", "link")
OLD_TOP_LEVEL = ("firmware", "link", "hil", "groundstation")
EMULATOR_SIGNS = re.compile(rb"class (EmulatedXBee|Air)\b|import pty\b|os\.openpty")


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append(node.module)
    return out


def _sources():
    for folder in (*OLD_TOP_LEVEL, "tests", "fuzz", "bench"):
        yield from (ROOT / folder).rglob("*.py")


def test_every_import_names_the_agc_namespace():
    bare = [(p.relative_to(ROOT), m) for p in _sources() for m in _imports(p)
            if m.split(".")[0] in OLD_TOP_LEVEL]
    assert bare == []


def test_robot_side_code_imports_only_the_robot_side_and_the_standard_library():
    allowed = {"agc.firmware", "agc.link", "serial"}
    found = []
    for folder in ROBOT_SIDE:
        for path in (ROOT / folder).rglob("*.py"):
            for m in _imports(path):
                top2 = ".".join(m.split(".")[:2])
                if m.startswith("agc.") and top2 not in allowed:
                    found.append((path.relative_to(ROOT), m))
                if m.split(".")[0] in ("numpy", "cv2", "pymavlink", "aiohttp"):
                    found.append((path.relative_to(ROOT), m))
    assert found == []


def test_the_robot_image_holds_firmware_link_and_pyserial_only(tmp_path):
    for app in ("leader", "follower"):
        image = tmp_path / f"{app}.pyz"
        build(app, image)
        with zipfile.ZipFile(image) as zf:
            names = zf.namelist()
            outside = [n for n in names if not n.startswith(("agc/firmware/", "agc/link/",
                                                              "serial/"))
                       and n not in ("agc/__init__.py", "__main__.py")]
            emulated = [n for n in names if n.endswith(".py")
                        and EMULATOR_SIGNS.search(zf.read(n))]
        assert outside == [] and emulated == []
        assert "agc/firmware/leader/main.py" in names and "agc/link/xbee.py" in names
