name: twin_logs
description: record logs from the simulated twin
