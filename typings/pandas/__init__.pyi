# pandas is checked as Any. pandas-stubs (when installed) types every scalar read from a frame
# as a union of twenty types, which forces a cast at each `row["x"]`; a fresh CI environment
# has no stubs at all. This stub makes both environments check the same thing: numpy, the
# standard library and the project's own types, not pandas' API.
from typing import Any

def __getattr__(name: str) -> Any: ...
