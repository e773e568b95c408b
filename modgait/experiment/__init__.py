"""The models x methods comparison (`modgait experiment`): grid definition (`grid`),
resumable execution through a server (`execute`), embedded server + workers (`local`),
aggregation of learning curves (`aggregate`), plots (`plots`) and the report (`report`)."""
