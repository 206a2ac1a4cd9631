"""Read-only views of capnp readers that read each field from capnp once.

A pycapnp reader decodes a field on every attribute access (~0.7 us: a name lookup in the schema, then
the conversion); a step reads the same fields of the same message several times, and several steps
read the same message. A StructView reads a field on first access through its schema field object
(`_get_by_field`, about 3x cheaper than by name) and keeps the value as a plain attribute: later reads
cost a Python attribute lookup. One view belongs to one received Message, so every subscriber of that
message shares it (selfdrive/messaging/context.py).

Values are what the reader returns, so what a step sees is exactly what the bytes say (Float32 fields
rounded as on the wire): nested structs are views, lists are tuples (of views for lists of structs),
enums stay capnp enums (`.raw`, `str()`), Text is str, Data bytes. Anything that is not a field
(`to_dict()`, `which()`, `schema`, `as_builder()`) is the reader's own.
"""
from __future__ import annotations

_SCALAR, _STRUCT, _LIST, _STRUCT_LIST = range(4)
# node id -> {field name: (schema field, kind, view class of the nested struct or None)}
_LAYOUTS: dict[int, dict] = {}
_VIEWS: dict[int, type] = {}


class _Field:
  """A field of a view class: read from capnp on first access, then cached in the instance (a non-data
  descriptor, as functools.cached_property, so the second read never reaches it). Unlike a __getattr__
  fallback it costs no AttributeError on the first read (CPython formats one per miss)."""
  __slots__ = ("name", "field", "kind", "sub")

  def __init__(self, name: str, field, kind: int, sub: type | None):
    self.name, self.field, self.kind, self.sub = name, field, kind, sub

  def __get__(self, view, owner=None):
    if view is None:
      return self
    value = view._r._get_by_field(self.field)
    if self.kind:
      value = decode(value, self.kind, self.sub)
    view.__dict__[self.name] = value
    return value


def layout(schema) -> dict:
  """How to read each field of a struct schema: {name: (schema field, kind, view class or None)}."""
  node_id = schema.node.id
  known = _LAYOUTS.get(node_id)
  if known is not None:
    return known
  out: dict = {}
  _LAYOUTS[node_id] = out   # before the fields: a recursive struct finds itself
  for name, field in schema.fields.items():
    which = field.proto.slot.type.which() if field.proto.which() == "slot" else "group"
    if which in ("struct", "group"):
      out[name] = (field, _STRUCT, view_class(field.schema))
    elif which == "list":
      element = field.proto.slot.type.list.elementType.which()
      out[name] = (field, _STRUCT_LIST, view_class(field.schema.elementType)) if element == "struct" else \
          (field, _LIST, None)
    else:
      out[name] = (field, _SCALAR, None)
  return out


def view_class(schema) -> type:
  """The StructView subclass of a struct schema (one per struct type, a descriptor per field)."""
  node_id = schema.node.id
  cls = _VIEWS.get(node_id)
  if cls is None:
    cls = _VIEWS[node_id] = type(f"{schema.node.displayName.rsplit('.', 1)[-1].split(':')[-1]}View", (StructView,), {})
    for name, (field, kind, sub) in layout(schema).items():
      setattr(cls, name, _Field(name, field, kind, sub))
  return cls


def decode(value, kind: int, sub: type | None):
  """A reader's field value as a view sees it."""
  if kind == _SCALAR:
    return value
  if kind == _STRUCT:
    return sub(value)
  if kind == _LIST:
    return tuple(value)
  return tuple(sub(x) for x in value)


class StructView:
  """A struct reader whose fields are read once (see the module docstring). Read-only, as a reader.
  Subclassed per struct type by view_class()."""
  __slots__ = ("_r", "__dict__")

  def __init__(self, reader):
    object.__setattr__(self, "_r", reader)

  def __getattr__(self, name: str):
    # not a field of the struct: the reader's own (to_dict, which, schema, as_builder, ...)
    if name.startswith("__"):
      raise AttributeError(name)
    return getattr(self._r, name)

  def __setattr__(self, name: str, value) -> None:
    raise AttributeError(f"cannot set {name!r}: a received message is read-only")

  def __dir__(self):
    return sorted(n for n in dir(type(self)) if isinstance(getattr(type(self), n, None), _Field))

  def __repr__(self) -> str:
    return f"{type(self).__name__}({self._r})"


def event_field_view(event, field, kind: int, sub: type | None):
  """The view of one union member of an Event reader (a struct, or a tuple for list services)."""
  return decode(event._get_by_field(field), kind, sub)
