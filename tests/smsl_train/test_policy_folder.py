"""Reading a shipped policy's training command back: the ``--set`` values that ``make policy``
passes again and the policy's README names."""

from smsl_train.policy_folder import command_overrides


def test_command_overrides_reads_each_set_as_the_shell_splits_it():
    command = ('smsl-train train --preset smsl --seed 0 --set env.gait_clock_hz=0 '
               '--set "amp.switches_raised=[150, 150]" --set=amp.smoothness_raised=null '
               '--set "env.rewards.smoothness_skills=[\\"biped\\"]"')
    assert command_overrides(command) == ["env.gait_clock_hz=0", "amp.switches_raised=[150, 150]",
                                          "amp.smoothness_raised=null",
                                          'env.rewards.smoothness_skills=["biped"]']


def test_command_overrides_ignores_words_that_only_start_like_the_option():
    assert command_overrides("smsl-train train --settings x --seed 3 --out runs/--set") == []
    assert command_overrides(None) == [] and command_overrides("smsl-train train --set") == []
