# nbgrader settings for the lmcore exercises: copy this file into your course folder (beside
# source/), or merge its lines into your own nbgrader_config.py.
c = get_config()  # noqa: F821 (nbgrader provides get_config)

# The stub of an answer: "..." instead of nbgrader's default `raise NotImplementedError()`.
# An unanswered cell then raises nothing, its self-check (lmcore.labs.selfcheck.self_check) prints
# "not answered yet", and Run All goes on. Under `nbgrader autograde` the self-checks raise,
# so an unanswered question scores 0. scripts/make_student_notebooks.py uses the same stub.
c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\n..."}
c.ClearSolutions.text_stub = "YOUR ANSWER HERE"
# the wall episode and the gamma sweep take seconds; a notebook never needs minutes
c.ExecutePreprocessor.timeout = 600
