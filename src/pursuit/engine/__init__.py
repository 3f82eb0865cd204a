"""The engine: the model of :mod:`pursuit.model` run fast, beside it.

Each compiled part implements the interface of a model part and names the model
function it equals; the tests compare every pair (to a stated tolerance where the
two round differently: tests/agreement.py):

=========================  ==========================================  ==============================
model (pursuit.model)      engine (pursuit.engine)                     how
=========================  ==========================================  ==============================
world.World                world.CompiledWorld                         compiled renderer, render jobs
retina.scale_patches       retina.scale_patches                        one fused pass
sparse.SparseCoder         sparse.CompiledSparseCoder                  pursuit on the Gram matrix,
                                                                       low-rank Gram update, one
                                                                       kernel per scale, float32
features.FeatureNormaliser features.CompiledNormaliser                 compiled z-score
actor_critic.*             actor_critic.CompiledActorCritic            kernels without ``psi``
agent.Agent                agent.CompiledAgent                         the scales in two threads,
                                                                       next frame rendered meanwhile
=========================  ==========================================  ==============================

``training.engine = "plain"`` runs the model as written instead. A rule the engine
has no kernel for (``coding.basis_rule``) runs as the model writes it, for that
stage only, and the run says so once.
"""

from __future__ import annotations

import os

# OpenMP's workers spin after a parallel region by default. On a 2-vCPU virtual machine (seen:
# AMD EPYC) the spinning worker takes the time the iteration's serial stages need: two threads
# then trained at 123 it/s against 522 with the workers sleeping (docs/performance.md). Read when
# numba first starts its OpenMP pool, so set here, before any kernel runs; a value of yours stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import sys  # noqa: E402

SAID: set[str] = set()      # the notes said in this process


def say_once(message: str) -> None:
    """A note on stderr, once per process: a stage the engine runs on the plain path, say."""
    if message not in SAID:
        SAID.add(message)
        print(f"note: {message}", file=sys.stderr)
