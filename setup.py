"""Build of the optional compiled kernel ``pin_nh._kernel`` (everything else is in pyproject.toml),
and the project root on ``sys.path`` in an editable install.

The kernel is compiled against the headers and libraries that the ``pin`` wheel ships under its
cmeel prefix (Pinocchio, eigenpy, Boost.Python; Eigen from ``cmeel-eigen``), all build
requirements. It is optional: without a C++ compiler the install still succeeds and pin_nh runs
its Python backend (``pin_nh.backends.compiled.status()`` says why).
"""
import hashlib
import importlib.metadata
import importlib.util
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.editable_wheel import editable_wheel


def cmeel_prefix() -> Path:
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or spec.origin is None:
        raise RuntimeError("the 'pin' wheel (Pinocchio) is needed to build pin_nh._kernel")
    # <prefix>/lib/pythonX.Y/site-packages/pinocchio/__init__.py
    return Path(spec.origin).resolve().parents[4]


def eigen_include(prefix: Path) -> Path:
    """Eigen's headers: beside Pinocchio's, or from ``cmeel-eigen`` (a build requirement) in the
    build environment. When the target environment already has ``pin``, cmeel's path hook makes
    that Pinocchio the importable one, and its prefix has no Eigen (only ``pin``'s runtime
    dependencies are installed there)."""
    candidates = [prefix / "include" / "eigen3"]
    for dist in importlib.metadata.distributions(name="cmeel-eigen"):
        candidates.append(Path(str(dist.locate_file("cmeel.prefix/include/eigen3"))))
    for d in candidates:
        if (d / "Eigen" / "Core").is_file():
            return d
    raise RuntimeError("Eigen's headers not found (looked in " + ", ".join(map(str, candidates)) + "); "
                       "the build requirement cmeel-eigen provides them")


class BuildKernel(build_ext):
    """Fill in the cmeel prefix's paths at build time (they live in the build environment)."""

    def build_extensions(self):
        try:
            import numpy

            prefix = cmeel_prefix()
            eigen = eigen_include(prefix)
        except (ImportError, RuntimeError) as exc:      # optional: the rest installs without it
            print(f"warning: pin_nh._kernel not built: {exc}", file=sys.stderr)
            self.extensions = []
            return
        for ext in self.extensions:
            ext.include_dirs += [str(prefix / "include"), str(eigen), numpy.get_include()]
            ext.library_dirs += [str(prefix / "lib")]
            # found at run time from the pin wheel's copies, which `import pinocchio` loads first
            ext.runtime_library_dirs += ["$ORIGIN/../cmeel.prefix/lib"]
        super().build_extensions()


class _RootPth:
    """An editable-install strategy that adds a ``.pth`` file naming the project root to the one
    setuptools chose (its import finder, which also maps ``pin_nh.robots`` to ``robots/``)."""

    def __init__(self, inner, name, root):
        self.inner, self.name, self.root = inner, name, root

    def __call__(self, wheel, files, mapping):
        self.inner(wheel, files, mapping)
        wheel.writestr(f"__editable__.{self.name}.root.pth", f"{self.root}\n")

    def __enter__(self):
        self.inner.__enter__()
        return self

    def __exit__(self, *exc):
        return self.inner.__exit__(*exc)


class EditableRootOnPath(editable_wheel):
    """``pip install -e .``: the project root goes on ``sys.path`` too. setuptools' finder comes
    after the path search, so from the folder that holds a clone named ``pin_nh`` (no
    ``__init__.py`` at its top) ``import pin_nh`` would find the clone as an empty namespace
    package; with the root on the path the search finds the real package, and a regular package
    anywhere on the path wins over namespace portions."""

    def _select_strategy(self, name, tag, build_lib):
        strategy = super()._select_strategy(name, tag, build_lib)
        return _RootPth(strategy, name, Path(__file__).resolve().parent)


SOURCE = "pin_nh/_kernel.cpp"
LOOP = "pin_nh/_loop.hpp"          # the compiled loop, included by _kernel.cpp
ROWS = "pin_nh/_rows.hpp"          # its row check, included by _loop.hpp
GROUND = "pin_nh/_ground.hpp"      # the contact search on a heightfield, included by _kernel.cpp
# compiled in and compared at import with the installed sources: a kernel left over from an older
# checkout (an editable install not rebuilt) is not used
_here = Path(__file__).parent
SOURCE_SHA256 = hashlib.sha256(b"".join((_here / f).read_bytes() for f in (SOURCE, LOOP, ROWS, GROUND))).hexdigest()

kernel = Extension(
    "pin_nh._kernel",
    sources=[SOURCE],
    depends=[LOOP, ROWS, GROUND],
    language="c++",
    define_macros=[
        # the compile definitions of Pinocchio's CMake targets (pinocchio_headers, pinocchio_default)
        ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
        ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
        ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
        ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
        ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
        ("PIN_NH_KERNEL_SOURCE_SHA256", f'"{SOURCE_SHA256}"'),
    ],
    libraries=["pinocchio_default", f"boost_python{sys.version_info.major}{sys.version_info.minor}", "eigenpy"],
    extra_compile_args=["-std=c++17", "-O2", "-g0", "-Wno-deprecated-declarations"],
    extra_link_args=["-s"],            # no debug symbols: 0.2 MB instead of 27
    optional=True,
)

setup(ext_modules=[kernel], cmdclass={"build_ext": BuildKernel, "editable_wheel": EditableRootOnPath})
