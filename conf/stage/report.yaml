name: report
description: figures, report.md and metrics.json
