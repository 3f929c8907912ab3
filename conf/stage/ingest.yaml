name: ingest
description: read robot logs and write the transitions artifact
