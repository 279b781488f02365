"""The architecture's import rules (STYLE.md): imports point one way between the packages, no
package has an import cycle inside it, library code does not import the CLI, and stereo stays
torch-free."""

import ast
import functools
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("synthloc", "synthgen", "detect", "stereo")


@functools.cache
def parsed(path: Path) -> tuple[ast.Module, tuple[ast.AST, ...]]:
    """A source file's tree and all of its nodes, parsed once for every test of this file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return tree, tuple(ast.walk(tree))


def imports(path: Path):
    """(module, is_top_level) for every import statement of a source file (top-level package name)."""
    tree, nodes = parsed(path)
    top = {id(node) for node in tree.body}
    for node in nodes:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], id(node) in top
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0], id(node) in top


def offending(package: str, forbidden: set[str], lazy_ok_in: tuple[str, ...] = ()):
    for path in sorted((ROOT / package).rglob("*.py")):
        for module, top_level in imports(path):
            if module in forbidden and not (path.name in lazy_ok_in and not top_level):
                yield f"{path.relative_to(ROOT)} imports {module}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def internal_imports(path: Path) -> set[str]:
    """The project modules a file imports, wherever the import statement is (top level, inside a
    function, under ``if TYPE_CHECKING``): a function-level import hides a cycle, it does not
    remove it."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in parsed(path)[1]:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            # ``from . import output`` and ``from synthgen import output`` import a submodule.
            found |= {f"{module}.{alias.name}" for alias in node.names} | {module}
    return found


def package_graph(package: str) -> dict[str, set[str]]:
    """Module -> the modules of the same package it imports (``__init__`` re-exports aside)."""
    files = {module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}
    graph = {}
    for name, path in files.items():
        if name == package:
            continue  # the package's __init__ may gather its modules
        graph[name] = {m for m in internal_imports(path) if m in files and m not in (name, package)}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a closed path) per strongly connected component with more than one module."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:  # Tarjan's algorithm
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(_closed_path(sorted(component), graph))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def _closed_path(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A cycle through the first module of a component, found by breadth-first search."""
    start, members = component[0], set(component)
    paths = {start: [start]}
    queue = [start]
    while queue:
        node = queue.pop(0)
        for nxt in sorted(graph[node] & members):
            if nxt == start:
                return paths[node] + [start]
            if nxt not in paths:
                paths[nxt] = paths[node] + [nxt]
                queue.append(nxt)
    raise AssertionError("a strongly connected component has a cycle")


def test_cycle_finder_sees_hidden_and_long_cycles(tmp_path):
    graph = {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": {"p.a"}, "p.d": {"p.a"}, "p.e": {"p.f"}, "p.f": {"p.e"}}
    assert cycles(graph) == [["p.a", "p.b", "p.c", "p.a"], ["p.e", "p.f", "p.e"]]
    assert cycles({"p.a": {"p.b"}, "p.b": set()}) == []


def test_no_import_cycles_inside_a_package():
    for package in PACKAGES:
        found = [" -> ".join(c) for c in cycles(package_graph(package))]
        assert found == [], f"import cycles in {package}: {found}"


def test_library_code_does_not_import_the_command_line():
    # Progress bars, logging set-up and exit codes belong to the CLI layer; library modules use
    # synthloc.progress and raise errors. Only cli.py and __main__.py import a cli module.
    bad = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path.name in ("cli.py", "__main__.py"):
                continue
            bad += [f"{path.relative_to(ROOT)} imports {m}" for m in sorted(internal_imports(path))
                    if m.endswith(".cli") or m == "synthloc.cli"]
    assert bad == []


def test_shared_package_imports_none_of_the_three():
    assert list(offending("synthloc", {"synthgen", "detect", "stereo", "torch", "torchvision"})) == []


def test_synthgen_imports_neither_detect_nor_stereo_nor_torch():
    assert list(offending("synthgen", {"detect", "stereo", "torch", "torchvision"})) == []


def test_stereo_knows_detections_only_as_data():
    # Only the CLI may compose stereo with a detector, lazily, for --checkpoint.
    forbidden = {"detect", "torch", "torchvision"}
    assert list(offending("stereo", forbidden, lazy_ok_in=("cli.py",))) == []


def test_detect_does_not_import_stereo():
    assert list(offending("detect", {"stereo"})) == []


def test_stereo_cli_starts_without_torch():
    code = ("import sys, stereo.cli, synthgen.cli; "
            "bad = [m for m in ('torch', 'torchvision', 'detect') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


# ------------------------------------------------------------------------ one home per convention
def package_files():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def where(predicate) -> list[str]:
    """The package files (relative paths) with an AST node for which ``predicate(node)`` holds."""
    found = []
    for path in package_files():
        if any(predicate(node) for node in parsed(path)[1]):
            found.append(str(path.relative_to(ROOT)))
    return found


def defines_class(name: str):
    return lambda node: isinstance(node, ast.ClassDef) and node.name == name


def calls_cv2(function: str):
    return lambda node: (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                         and node.func.attr == function and isinstance(node.func.value, ast.Name)
                         and node.func.value.id == "cv2")


def test_each_shared_type_is_defined_once():
    for name, home in [("Rig", "synthgen/camera.py"), ("Detections", "synthloc/detections.py"),
                       ("StereoGeometry", "synthloc/stereo_geometry.py"), ("StereoCalibration", "stereo/calib.py"),
                       ("LabelMap", "detect/data.py")]:
        assert where(defines_class(name)) == [home], name


def test_the_rectification_and_reprojection_calls_live_in_the_geometry_contract():
    # One cv2.stereoRectify call (flags, alpha) and one Q reprojection, which synthgen and stereo share.
    for function in ("stereoRectify", "reprojectImageTo3D"):
        assert where(calls_cv2(function)) == ["synthloc/stereo_geometry.py"], function


def test_calib_yaml_is_laid_out_in_one_place():
    def calib_mapping(node):
        keys = {k.value for k in node.keys if isinstance(k, ast.Constant)} if isinstance(node, ast.Dict) else set()
        return {"image_size", "K1", "T"} <= keys

    assert where(calib_mapping) == ["synthloc/stereo_geometry.py"]


def test_synthgen_takes_its_stereo_formulas_from_the_contract():
    # Disparity and back-projection of the virtual rig are the ones stereo measures with.
    text = (ROOT / "synthgen" / "camera.py").read_text(encoding="utf-8")
    assert "from synthloc.stereo_geometry import" in text
    assert "baseline_m /" not in text and "* z / self.focal_px" not in text


def test_depth_and_disparity_convert_in_one_module():
    # Z = f * B / (d + doffs) and its inverse: a division by or of f * B happens in the contract only.
    def uses_fb(node):
        if not (isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Div, ast.Mult))):
            return False
        names = {n.attr for n in (node.left, node.right) if isinstance(n, ast.Attribute)}
        return (isinstance(node.op, ast.Div) and "fb" in names) or {"focal_px", "baseline_m"} <= names

    assert where(uses_fb) == ["synthloc/stereo_geometry.py"]


def defines_function(name: str):
    return lambda node: isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == name


def test_each_coco_convention_has_one_home():
    # synthloc's COCO conventions live by concept: box formats, segmentation codecs, the one
    # validator, what a JSON number is, and the dataset assembly; none has a second copy or shim.
    homes = {"synthloc/boxes.py": ("boxes_xyxy_to_xywh", "boxes_xywh_to_xyxy", "mask_bbox_xywh"),
             "synthloc/masks.py": ("encode_rle", "decode_segmentation", "segmentation_to_rles", "mask_to_segmentation",
                                   "mask_to_polygons", "rle_run_lengths", "segmentation_problem"),
             "synthloc/coco_schema.py": ("dataset_problems", "result_problem", "check_file_name",
                                         "annotation_field_problems"),
             "synthloc/json_values.py": ("is_int", "is_number"),
             "synthloc/coco.py": ("annotation_from_mask", "categories_from_names", "new_dataset", "load_dataset",
                                  "resolve_image_path")}
    for home, names in homes.items():
        for name in names:
            assert where(defines_function(name)) == [home], name


# ------------------------------------------------------------------------------------- sizes
MAX_FILE_LINES, MAX_FUNCTION_LINES = 500, 80
# Today's exceptions (issue 19): a new one fails; remove an entry once its file or function fits.
LONG_FILES = {"detect/train.py"}
LONG_FUNCTIONS = {"synthloc/draw.py:draw_instances"}


def test_library_files_and_functions_stay_small():
    # Argument-parser builders (``build_parser``) are a list of flags and may be longer.
    files, functions = set(), set()
    for path in package_files():
        rel = str(path.relative_to(ROOT))
        if len(path.read_text(encoding="utf-8").splitlines()) > MAX_FILE_LINES:
            files.add(rel)
        for node in parsed(path)[1]:
            if (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name != "build_parser"
                    and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES):
                functions.add(f"{rel}:{node.name}")
    assert files - LONG_FILES == set(), f"library files over {MAX_FILE_LINES} lines"
    assert functions - LONG_FUNCTIONS == set(), f"functions over {MAX_FUNCTION_LINES} lines"


# ------------------------------------------------------------------------- library first, CLI last
def test_stereo_commands_are_thin_shells_over_the_library():
    # Issue 19: the CLI parses, calls the library (stereo.runs, stereo.localizer, ...) and maps
    # errors; library files stay under 500 lines and functions under 80 (argument parsers aside).
    too_long = []
    for path in sorted((ROOT / "stereo").rglob("*.py")):
        lines = len(path.read_text(encoding="utf-8").splitlines())
        if lines > (400 if path.name == "cli.py" else 500):
            too_long.append(f"{path.relative_to(ROOT)}: {lines} lines")
        too_long += [f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {node.end_lineno - node.lineno + 1} lines"
                     for node in parsed(path)[1] if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                     and node.end_lineno - node.lineno + 1 > 80 and node.name != "build_parser"]
    assert too_long == []
