"""
The SolveBatch service (~/solve_batch): the message onto the pipeline's `batch`.

It runs on the planner companion with ~/solve_path. `request_of` maps a request to the
pipeline's `Request`; `fill` maps a Batched into the response.
"""

import time

from ik_service.pipeline import run
from ik_service.pipeline.errors import Code, code_of_reason, RequestError
from ik_service.pipeline.options import SOLVER_FIELDS
from ik_service.pipeline.requests import Request
from ik_service.ros.boundary import serve
from ik_service.ros.conversions import Converted, pose_row, sequence
from ik_service.ros.lanes import LONG_BATCH
from ik_service_interfaces.srv import SolveBatch
import numpy as np

Response = SolveBatch.Response


class SolveBatchService:
    """~/solve_batch of a host IKServiceNode, on `node`."""

    def __init__(self, host, node, qos, group, lanes):
        """
        Create the service on `node` (the planner companion) in callback `group`.

        lanes: the node's `Lanes`: a batch of more than LONG_BATCH targets runs on the long
        lane, a smaller one on the short.
        """
        self._host, self._node, self._lanes = host, node, lanes
        node.create_service(SolveBatch, host.resolve_service_name('~/solve_batch'),
                            self._on_call, qos_profile=qos, callback_group=group)

    async def _on_call(self, message, response):
        """Serve one call on its lane; every failure becomes an error code, never raised."""
        started = time.perf_counter()
        count = len(message.targets) + len(message.target_values) // 7

        def call():
            context = self._host.call_context()
            return serve(self._host.get_logger(), 'solve_batch', Response,
                         lambda: fill(response, run.batch(context, request_of(message)),
                                      started))

        return await self._lanes.run(self._node, call, long=count > LONG_BATCH)


def request_of(message):
    """
    Return the pipeline's Request of a SolveBatch request.

    The targets are read as rows (N, 7): target_values without a copy (a float64[] arrives
    as an array), or `targets` pose by pose. RequestError INVALID_REQUEST for both given,
    or target_values not 7 per target; the count is checked by the pipeline before any pose
    is converted.
    """
    flat = np.asarray(message.target_values, dtype=np.float64)
    if len(flat) and len(message.targets):
        raise RequestError(Code.INVALID_REQUEST, f'{len(message.targets)} targets and '
                           f'{len(flat)} target_values: give one or the other')
    if len(flat) % 7:
        raise RequestError(Code.INVALID_REQUEST, f'{len(flat)} target_values: 7 per target '
                           '(x y z qx qy qz qw)')
    if len(flat):
        poses, field = flat.reshape(-1, 7), 'target_values'
    else:
        poses, field = Converted(message.targets, lambda _, pose: pose_row(pose)), 'targets'
    return Request(
        tips=(message.tip_frame,), poses=poses, poses_field=field, frame=message.frame_id,
        seed_names=tuple(message.seed_names), seed_positions=message.seed_positions,
        settings={name: getattr(message, name) for name in SOLVER_FIELDS},
        collisions=message.collisions, group=message.group)


def fill(response, batched, started):
    """
    Fill `response` (a fresh SolveBatch.Response) from a Batched; return it.

    A bad target's code is INVALID_REQUEST (and so is the answer's), and the message names
    the first bad ones; the good targets are solved all the same.
    """
    model, result, invalid = batched
    count = len(result.success)
    response.joint_names = list(model.joint_names)
    response.solved = result.success.tolist()
    by_reason = {reason: int(code_of_reason(reason)) for reason in set(result.reasons)}
    codes = np.fromiter((by_reason[reason] for reason in result.reasons), dtype=np.int32,
                        count=count)
    codes[result.success] = Code.SUCCESS
    codes[list(invalid)] = Code.INVALID_REQUEST
    response.error_codes = sequence(codes, 'i')
    response.positions = sequence(result.theta, 'd')
    solved = int(result.success.sum())
    response.success = solved == count
    # a bad target makes the whole answer INVALID_REQUEST, though the good ones are solved
    response.error_code = int(Code.SUCCESS if response.success else
                              Code.INVALID_REQUEST if invalid else Code.NO_IK_SOLUTION)
    response.message = (f'{solved} of {count} targets solved by {result.workers} '
                        f'workers in {result.elapsed:.3g} s')
    if invalid:
        shown = '; '.join(invalid[i] for i in sorted(invalid)[:5])
        more = f' (and {len(invalid) - 5} more)' if len(invalid) > 5 else ''
        response.message += f'; {len(invalid)} bad targets not solved: {shown}{more}'
    response.solve_time = time.perf_counter() - started
    return response
