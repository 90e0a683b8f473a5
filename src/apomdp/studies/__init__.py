"""User studies with people: study files, counterbalancing, questionnaires, statistics, export
and report."""
