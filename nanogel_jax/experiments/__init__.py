"""Experiments as data: frozen configurations run by library functions that write
resumable run folders (``pull.PairedPull`` / ``pull.run_pull``; the plans of
``readings``; the publication's experiments of ``publication`` and the report of a
reproduction, ``report``)."""
