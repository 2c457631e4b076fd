"""``erl-audit diff OLD_OUT NEW_OUT``: what changed between two audits of the same logs.

Both sides are output folders as ``erl-audit audit`` writes them (one log's folder holding
``audit.json``, or a fleet folder with ``logs.parquet`` and one folder per log), or one grid
point of an ``erl-audit sweep`` folder (``SWEEP_OUT@N`` or ``SWEEP_OUT@key=value``, read from
``sweep_approaches.parquet``). Nothing is re-audited: the diff reads the artifacts.

Logs are matched by input fingerprint, else by source path, else by log id (the source file
name breaking ties between equal log ids); the rest are listed as present on one side only.
Per matched log and approach it compares the verdict, the Table I trigger, the first
recomputed and the recorded revocation, min τ, time below τ_safe, clearance and energy
(recorded and ERL-gated), the findings (matched by kind and overlapping interval: added,
removed, severity changed, moved) and the manifests. :func:`regressions_of` applies the
regression rule stated in the README; the schema of ``diff.json`` is ``docs/diff.md``.

One job per module:

- :mod:`.sides`: read one side (:class:`LogAudit`, :class:`AuditSet`, :func:`read_side`);
- :mod:`.match`: pair the logs of the two sides (:func:`match_logs`);
- :mod:`.compare`: compare a pair's approach values, findings and manifests;
- :mod:`.regressions`: the regression rule (:func:`regressions_of`);
- :mod:`.result`: the diff of a pair and of two sides (:func:`diff_pair`, :func:`diff_sets`);
- :mod:`.rows`: the summary counts and the row of a changed log, shared by every output;
- :mod:`.document`: ``diff.json``; :mod:`.text`: the terminal summary and ``diff.md``;
  :mod:`.overlays`: the trust traces ``diff.html`` overlays;
- :mod:`.arguments`: its command line (:func:`~.arguments.add_diff_parser`, light: every
  CLI start imports it); :mod:`.command`: the subcommand (:func:`~.command.run_diff`).
"""
