"""SUNDIALS' error messages of a segment's IDA routed to dedae's debug log instead of stdout.

scikit-sundae installs an error handler that prints each SUNDIALS message (``[IDASolve, Error: -22] ...``) on
stdout. A failed step's message also comes back in the step's result, which the run reports or recovers from (an
arclength leg takes over where IDA's corrector fails next to a fold or slack), so the print only corrupts what a
user reads there: a ``dedae run`` summary, a script's own output. Each segment's solver gets a handler of ours
instead, through the SUNDIALS C API on the solver's SUNContext (the field after the IDA memory pointer in
scikit-sundae's compiled object, whose layout :func:`dedae.transient.step_growth.ida_memory` checks first; where it
does not match, the solver keeps scikit-sundae's handler). A handler per solver, not a redirect of ``sys.stdout``:
a redirect is process-wide and a study's in-process workers step their segments in threads.
"""

from __future__ import annotations

import ctypes
import logging

from dedae.transient.step_growth import MEM_OFFSET, ida_library, ida_memory

_log = logging.getLogger(__name__)

#: the SUNContext pointer: the compiled solver's field right after the IDA memory pointer
_CTX_OFFSET = MEM_OFFSET + ctypes.sizeof(ctypes.c_void_p)

#: SUNErrHandlerFn: (line, function, file, message, error code, user data, SUNContext)
_HANDLER = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int,
                            ctypes.c_void_p, ctypes.c_void_p)


def _text(raw) -> str:
    return raw.decode("utf-8", "replace") if raw else ""


@_HANDLER
def _to_log(line, function, file, message, code, user_data, context):
    _log.debug("SUNDIALS: [%s, error %d] %s", _text(function), code, _text(message).replace(", ,", ",").strip())


def route_messages_to_log(solver) -> bool:
    """Replace an initialised scikit-sundae IDA solver's error handler (after ``init_step``, where scikit-sundae
    installs its own) by one that logs at debug level; False where the solver's layout or the library is not the
    one this module knows (the print stays)."""
    mem = ida_memory(solver)
    lib = ida_library() if mem is not None else None
    if lib is None:
        return False
    context = ctypes.c_void_p.from_address(id(solver._IDA__IDA) + _CTX_OFFSET).value
    if not context:
        return False
    clear, push = lib.SUNContext_ClearErrHandlers, lib.SUNContext_PushErrHandler
    clear.argtypes, clear.restype = [ctypes.c_void_p], ctypes.c_int
    push.argtypes, push.restype = [ctypes.c_void_p, _HANDLER, ctypes.c_void_p], ctypes.c_int
    return clear(context) == 0 and push(context, _to_log, None) == 0
