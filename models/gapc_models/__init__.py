"""gapc_models: the DEVO / TinyDEVO model family (PyTorch), patch-graph bookkeeping,
NumPy references of the custom ops, a small event-camera simulator and MAC/param accounting.

Only `config`, `patchgraph`, `refops`, `events` and `accounting` are importable without torch.
"""
