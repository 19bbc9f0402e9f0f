"""ROS 2 without a ROS install: message types and CDR (``rosbags``), the ``rmw_zenoh`` wire
format (key expressions, attachments, liveliness tokens), a Zenoh participant, and tf.

``messages`` converts between ROS messages and graphkit's data; ``wire`` holds the
``rmw_zenoh`` formats as pure functions; ``node`` is the participant the live source and
the publishing sinks share; ``tf`` composes camera poses from ``/tf`` and ``/tf_static``.
"""
