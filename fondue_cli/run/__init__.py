"""The run: plan → move to the start → track → stop (:mod:`.loop`), its data
(:mod:`.record`) and its report (:mod:`.report`)."""
