name: site
description: every system's report in one browsable page (reports/index.html, index.md)
