"""Base class for every configuration section: unknown keys are errors, values are validated,
and no float may be NaN or infinite (a NaN would pass every bound and poison the run)."""
from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)
