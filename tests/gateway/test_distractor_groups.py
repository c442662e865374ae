"""Pieces the verifier groups into one object are one distractor in the answer (issue 14); bad groups escalate."""

import asyncio

from gateway.flow import ReoiFlow
from shared.contracts import SelectRequest
from shared.settings import Settings
from shared.tensors import encode_array
from tests.gateway.fakes import FakeStages, observation_png

PLANS = [[[0.0, 0.0, 0.3, 0.0]] * 6] * 3


class GroupingStages(FakeStages):
    """The box's flagged segment (id 1) answered with `groups`; with `second`, a second flagged piece (id 3, the
    box's top rows cut out of segment 1) that the verifier groups with it."""

    def __init__(self, groups, second: bool = True, **kwargs):
        super().__init__(**kwargs)
        self.groups, self.second = groups, second

    async def segment(self, request):
        answer = await super().segment(request)
        if not self.second or request.images.shape[0] != 1:
            return answer
        id_maps = answer.id_maps.to_numpy().copy()
        id_maps[0, 20:23][id_maps[0, 20:23] == 1] = 3          # rows 20-22 of the box: a segment of its own
        box = next(i for i in answer.instances[0] if i.id == 1)
        top = box.model_copy(update={"id": 3, "bbox": [20, 20, 32, 23], "area": 36})
        rest = box.model_copy(update={"bbox": [20, 23, 32, 32], "area": 108})
        instances = [rest if i.id == 1 else i for i in answer.instances[0]] + [top]
        return answer.model_copy(update={"id_maps": encode_array(id_maps), "instances": [instances]})

    async def distractors(self, request):
        answer = await super().distractors(request)
        return answer.model_copy(update={"groups": self.groups})


def _select(stages):
    request = SelectRequest(observation=observation_png(), plans=PLANS)
    return asyncio.run(ReoiFlow(stages, Settings(distractor_frame_k=5)).select(request))


def test_grouped_pieces_are_one_distractor_with_one_box():
    plain = _select(GroupingStages([]))
    assert sorted(d.mask_id for d in plain.distractors) == [1, 3] and all(d.parts == [] for d in plain.distractors)
    answer = _select(GroupingStages([[1, 3]]))
    assert answer.decision == "execute"
    (one,) = answer.distractors
    assert one.mask_id == 1 and one.parts == [1, 3] and one.bbox == [20, 20, 32, 32]


def test_a_group_naming_an_unflagged_segment_escalates():
    answer = _select(GroupingStages([[1, 2]], second=False))        # 2 is the robot, never flagged
    assert answer.decision == "escalate" and answer.selected is None
