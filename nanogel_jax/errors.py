"""What a run raises or warns when it cannot go on as asked (no JAX import here, so the
command line can catch them without loading it)."""


class CapacityWarning(UserWarning):
    """A fixed capacity overflowed inside the compiled loop and was grown on the host."""


class CutOffWarning(UserWarning):
    """The traced cut-off (``Params.r_cut``) reaches beyond the pairs the static model
    lists (its topology's cut-off plus the skin): the pairs in between never form."""


class NonFiniteWarning(UserWarning):
    """A realisation of a run with ``throw=False`` went non-finite and froze at its last
    good step; the others went on."""


class CapacityError(RuntimeError):
    """A capacity kept overflowing where growing it cannot help; the message names the
    likely cause."""


class NonFiniteError(FloatingPointError):
    """A run produced non-finite values; the message names the quantity and the step."""
