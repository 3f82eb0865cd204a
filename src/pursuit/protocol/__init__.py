"""How a model meets the outside world, and how it is measured.

- :mod:`.controller`: the :class:`~.controller.Controller` protocol (``reset``, ``step``)
  and the trained model's controller;
- :mod:`.evaluation`: the paper's test protocol (§3.2), through the protocol only;
- :mod:`.servo`: a calibrated visual servo, the engineered baseline.
"""
