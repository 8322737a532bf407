"""One parameter list for a functional/Module twin (``docs/conventions.md#api-shape``).

A function such as :func:`~torchglare.optics.psf` declares its settings once; its Module twin takes the
same settings in ``__init__`` and the input in ``forward``. :func:`module_settings` derives the twin's
``__init__`` from the function's signature (``help()`` and :func:`inspect.signature` show the full
list), binds a call against it (a wrong or missing argument is a ``TypeError`` that names it) and
hands the bound settings, defaults filled in, to the Module's own code. :func:`same_parameters` does
the same for a function that takes another's parameters unchanged.
"""

from __future__ import annotations

import functools
import inspect
import types

__all__ = ["settings_signature", "module_settings", "same_parameters", "arguments"]


def settings_signature(fn, inputs) -> inspect.Signature:
    """``fn``'s signature without its ``inputs`` (the names that a Module takes in ``forward``)."""
    sig = inspect.signature(fn)
    unknown = set(inputs) - set(sig.parameters)
    if unknown:
        raise TypeError(f"{fn.__name__} has no parameters {sorted(unknown)}")
    return sig.replace(parameters=[p for p in sig.parameters.values() if p.name not in inputs],
                       return_annotation=inspect.Signature.empty)


def _bind(sig: inspect.Signature, owner: str, args, kwargs) -> inspect.BoundArguments:
    try:
        bound = sig.bind(*args, **kwargs)
    except TypeError as e:  # "got an unexpected keyword argument 'x'", "missing a required argument: 'y'"
        raise TypeError(f"{owner}: {e}") from None
    bound.apply_defaults()
    return bound


def arguments(fn, namespace: dict, inputs=()) -> dict:
    """The values of ``fn``'s parameters but ``inputs``, read from ``namespace`` (``locals()`` as the
    first statement of ``fn``: its arguments as called, defaults filled in)."""
    return {name: namespace[name] for name in settings_signature(fn, inputs).parameters}


def module_settings(fn, *, inputs):
    """Decorator for the ``__init__`` of ``fn``'s Module twin, written ``__init__(self, settings, *, …)``.

    The decorated ``__init__`` takes ``fn``'s parameters but ``inputs``, as ``fn`` declares them (kind,
    order, defaults), followed by the keyword-only parameters that the Module's own ``__init__``
    declares after ``settings`` (``dtype``, ``device``, …, which only a Module has). It binds a call
    against that signature and calls the Module's code with ``settings``, a
    :class:`types.SimpleNamespace` of every setting (defaults filled in), and those keywords.
    """
    settings = settings_signature(fn, inputs)

    def decorate(init):
        own = list(inspect.signature(init).parameters.values())
        if len(own) < 2 or own[1].name != "settings" or any(p.kind != p.KEYWORD_ONLY for p in own[2:]):
            raise TypeError(f"{init.__qualname__} must be written __init__(self, settings, *, module-only keywords)")
        extra = own[2:]
        clash = {p.name for p in extra} & set(settings.parameters)
        if clash:
            raise TypeError(f"{init.__qualname__} declares {sorted(clash)}, which are settings of {fn.__name__}")
        full = inspect.Signature([own[0], *settings.parameters.values(), *extra], return_annotation=None)
        names = {p.name for p in extra}

        @functools.wraps(init)
        def __init__(self, *args, **kwargs):
            mine = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
            bound = _bind(settings, f"{type(self).__name__}()", args, kwargs)
            init(self, types.SimpleNamespace(**bound.arguments), **mine)

        __init__.__signature__ = full
        return __init__

    return decorate


def same_parameters(fn):
    """Decorator for a function written ``g(*args, **kwargs)`` that takes ``fn``'s parameters unchanged:
    ``g`` gets ``fn``'s signature, and a call is bound against it (defaults filled in) before ``g`` runs."""
    sig = inspect.signature(fn)

    def decorate(g):
        @functools.wraps(g)
        def wrapper(*args, **kwargs):
            bound = _bind(sig, f"{g.__name__}()", args, kwargs)
            return g(*bound.args, **bound.kwargs)

        wrapper.__signature__ = sig.replace(return_annotation=inspect.signature(g).return_annotation)
        return wrapper

    return decorate
