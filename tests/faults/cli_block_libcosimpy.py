"""sitecustomize for the fault tests: makes ``import libcosimpy`` fail as if it were not installed."""
import sys


class _BlockLibcosimpy:
    def find_spec(self, name, path=None, target=None):
        if name == "libcosimpy" or name.startswith("libcosimpy."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _BlockLibcosimpy())
