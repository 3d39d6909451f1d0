"""The ``distillhub`` commands, one module per group; each command adds its arguments, calls one
library function and prints (:class:`~distillhub.commands.base.Command`).

- :mod:`.evaluate`: ``eval``, ``table``;
- :mod:`.legacy`: ``import``;
- :mod:`.training`: ``distill``, ``rl``;
- :mod:`.registry`: ``list``, ``search``, ``show``, ``pull``, ``verify``, ``rm``, ``push``;
- :mod:`.fidelity`: ``fidelity``;
- :mod:`.nasbench`: ``nasbench build``, ``nasbench replay``;
- :mod:`.curves`: ``curves``;
- :mod:`.site`: ``site``.

Nothing here imports torch, pandas or scipy at import time: a command imports what it uses when it runs.
"""
