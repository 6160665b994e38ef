"""Configuration: documented fields, the one strict table loader, the registry, safe file reading."""

from ehservo.config.fields import (
    FieldInfo,
    check_value,
    closest,
    fields_of,
    from_mapping,
    param,
    parse_override,
    set_dotted,
    to_mapping,
    unknown_key_error,
    validate,
)

__all__ = [
    "FieldInfo",
    "check_value",
    "closest",
    "fields_of",
    "from_mapping",
    "param",
    "parse_override",
    "set_dotted",
    "to_mapping",
    "unknown_key_error",
    "validate",
]
