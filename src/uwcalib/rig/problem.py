"""The rig's joint least-squares problem: residuals and the analytic, sparse Jacobian of every
corner of every camera over every camera's free lens parameters, each non-reference camera's pose
relative to the first, and every capture's board pose in the first camera's frame.

A corner ``X`` (board frame) of capture ``i`` seen by camera ``c`` lands at

    y = R_i X + t_i                 (the first camera's frame; the board pose of capture i)
    p = R_c y + t_c                 (camera c's frame; (R_c, t_c) = (I, 0) for the first camera)
    u = project_c(params_c, p)

— the multi-camera bundle adjustment of mrcal (``mrcal.optimize``, every camera's intrinsics and
extrinsics with every frame's pose) and of OpenCV's ``stereoCalibrate`` (two cameras, one pose
per joint capture), here over the captures seen by any subset of the cameras. The Jacobian is
the chain rule over the models' own Jacobians (d pixel / d point, d pixel / d params) and
``cv2.Rodrigues``' derivative, as :class:`uwcalib.refine.JointProblem` does for one camera.

x = (free params of camera 0, …, of camera C−1,
     (rvec, t) of cameras 1 … C−1 (6 each),
     (rvec, t) of every board pose (6 each)).
The first ``n_calibration`` entries (lens parameters and rig transforms) are what the rig's
covariance keeps; the board poses after them are nuisance parameters.
"""

from __future__ import annotations

import numpy as np

from ..core.geometry import rotations_and_jacobians

#: px: the residual of a corner outside its model's domain (as the single-camera refinement)
OUT_OF_DOMAIN_PX = 1e4


class RigProblem:
    """models: C camera models; params: C start vectors; free: C (D_c,) bool masks.
    board: C arrays (M_c, 3) of board points; observed: C arrays (M_c, 2) of pixels;
    pose_of_corner: C int arrays (M_c,), the board pose (0 … V−1) each corner belongs to;
    n_poses: V. Residual rows: camera 0's corners (u then v), then camera 1's, …"""

    def __init__(self, models, params, free, board, observed, pose_of_corner, n_poses: int):
        self.models = list(models)
        self.params = [np.asarray(p, float).copy() for p in params]
        self.free = [np.asarray(f, bool) for f in free]
        self.board = [np.asarray(b, float).reshape(-1, 3) for b in board]
        self.observed = [np.asarray(o, float).reshape(-1, 2) for o in observed]
        self.pose_of_corner = [np.asarray(p, np.int64) for p in pose_of_corner]
        self.n_cameras = len(self.models)
        self.n_poses = int(n_poses)
        self.n_free = [int(f.sum()) for f in self.free]
        self.intrinsic_start = np.concatenate([[0], np.cumsum(self.n_free)]).astype(int)  # (C + 1,)
        self.rig_start = int(self.intrinsic_start[-1])
        self.pose_start = self.rig_start + 6 * (self.n_cameras - 1)
        self.n_calibration = self.pose_start
        self.n_unknowns = self.pose_start + 6 * self.n_poses
        self.n_corners = [len(b) for b in self.board]
        self.row_start = np.concatenate([[0], np.cumsum(2 * np.array(self.n_corners))]).astype(int)
        self.n_rows = int(self.row_start[-1])

    # --- packing ------------------------------------------------------------------------------
    def pack(self, params, rig_rvecs, rig_tvecs, pose_rvecs, pose_tvecs) -> np.ndarray:
        """params: C vectors; rig_rvecs, rig_tvecs: (C−1, 3); pose_rvecs, pose_tvecs: (V, 3)."""
        parts = [np.asarray(p, float)[f] for p, f in zip(params, self.free)]
        rig = np.column_stack([np.asarray(rig_rvecs, float).reshape(-1, 3), np.asarray(rig_tvecs, float).reshape(-1, 3)])
        poses = np.column_stack([np.asarray(pose_rvecs, float).reshape(-1, 3),
                                 np.asarray(pose_tvecs, float).reshape(-1, 3)])
        return np.concatenate([*parts, rig.ravel(), poses.ravel()])

    def unpack(self, x):
        """→ (params: C vectors, rig (C−1, 6) rvec|t, poses (V, 6) rvec|t)."""
        params = []
        for c in range(self.n_cameras):
            p = self.params[c].copy()
            p[self.free[c]] = x[self.intrinsic_start[c]:self.intrinsic_start[c + 1]]
            params.append(p)
        rig = x[self.rig_start:self.pose_start].reshape(-1, 6)
        poses = x[self.pose_start:].reshape(-1, 6)
        return params, rig, poses

    # --- the maps -----------------------------------------------------------------------------
    def _geometry(self, x):
        params, rig, poses = self.unpack(x)
        R_pose, dR_pose = rotations_and_jacobians(poses[:, :3])
        if len(rig):
            R_rig, dR_rig = rotations_and_jacobians(rig[:, :3])
        else:
            R_rig, dR_rig = np.zeros((0, 3, 3)), np.zeros((0, 3, 3, 3))
        return params, rig, poses, R_pose, dR_pose, R_rig, dR_rig

    def _camera_points(self, c, poses, R_pose, rig, R_rig):
        """(y (M_c, 3) in the first camera's frame, p (M_c, 3) in camera c's)."""
        k = self.pose_of_corner[c]
        y = np.einsum("mij,mj->mi", R_pose[k], self.board[c]) + poses[k, 3:]
        if c == 0:
            return y, y
        return y, y @ R_rig[c - 1].T + rig[c - 1, 3:]

    def residuals(self, x) -> np.ndarray:
        """(n_rows,) projected − detected, px (a corner outside its model's domain: 1e4 px)."""
        params, rig, poses, R_pose, _, R_rig, _ = self._geometry(x)
        out = []
        for c in range(self.n_cameras):
            _, p = self._camera_points(c, poses, R_pose, rig, R_rig)
            r = self.models[c].project(params[c], p) - self.observed[c]
            r[~np.isfinite(r)] = OUT_OF_DOMAIN_PX
            out.append(r.ravel())
        return np.concatenate(out)

    def camera_residuals(self, x) -> list[np.ndarray]:
        """Per camera, (M_c, 2) px."""
        r = self.residuals(x)
        return [r[self.row_start[c]:self.row_start[c + 1]].reshape(-1, 2) for c in range(self.n_cameras)]

    def jacobian(self, x):
        """Sparse (n_rows, n_unknowns) CSR Jacobian of :meth:`residuals`."""
        from scipy.sparse import csr_matrix

        params, rig, poses, R_pose, dR_pose, R_rig, dR_rig = self._geometry(x)
        rows, cols, data = [], [], []
        for c in range(self.n_cameras):
            M = self.n_corners[c]
            if M == 0:
                continue
            k = self.pose_of_corner[c]
            y, p = self._camera_points(c, poses, R_pose, rig, R_rig)
            _, J_point, J_params, ok = self.models[c].jacobians(params[c], p)  # (M,2,3), (M,2,D)
            J_point, J_params = J_point.copy(), J_params.copy()
            J_point[~ok] = 0.0
            J_params[~ok] = 0.0
            R_c = np.eye(3) if c == 0 else R_rig[c - 1]
            J_y = J_point @ R_c  # d u / d y, (M, 2, 3)
            # d y / d rvec_k = dR_k X → (M, 3, 3) [corner, xyz, k]
            d_y_d_rvec = np.einsum("mkij,mj->mik", dR_pose[k], self.board[c])
            blocks = [J_params[:, :, self.free[c]]]
            block_cols = [np.broadcast_to(self.intrinsic_start[c] + np.arange(self.n_free[c]), (M, self.n_free[c]))]
            if c > 0:
                d_p_d_rig_rvec = np.einsum("kij,mj->mik", dR_rig[c - 1], y)
                blocks += [J_point @ d_p_d_rig_rvec, J_point]
                base = self.rig_start + 6 * (c - 1)
                block_cols.append(np.broadcast_to(base + np.arange(6), (M, 6)))
            blocks += [J_y @ d_y_d_rvec, J_y]
            block_cols.append(self.pose_start + 6 * k[:, None] + np.arange(6)[None, :])
            J = np.concatenate(blocks, axis=2)  # (M, 2, n)
            col = np.concatenate(block_cols, axis=1)  # (M, n)
            n = J.shape[2]
            row = self.row_start[c] + 2 * np.arange(M)[:, None] + np.arange(2)[None, :]  # (M, 2)
            rows.append(np.broadcast_to(row[:, :, None], (M, 2, n)).ravel())
            cols.append(np.broadcast_to(col[:, None, :], (M, 2, n)).ravel())
            data.append(J.ravel())
        return csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.n_rows, self.n_unknowns))
