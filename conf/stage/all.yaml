name: all
description: run stage.chain in one process (multirun ablations)
chain: [collect, cluster, fit, derive, evaluate]
