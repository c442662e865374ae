"""`reoi bench`: the paper's Table 1 (prediction quality) and Table 2 (planning) in simulation.

trials.py  random task configurations with novel distractors, K plans, the simulator's truth
client.py  the system under test: the gateway over HTTP or ReoiFlow in process (+ oracle / trust calls)
metrics.py SSIM/PSNR (full and in-distribution component), detection, inpainting, compositing, verifier
runner.py  one trial -> a TrialResult per method; the benchmark -> the summary dict (`--json`)
report.py  the Markdown tables (rich) and the self-contained HTML report
cli.py     the typer command
capture.py the verifier requests of bench trials saved with their truth (`reoi replay capture`)
replay.py  those requests judged again with other verifier settings -> the planning figures (`reoi replay run`)
"""
